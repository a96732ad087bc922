"""Learned members checked against a system's known answer: its true safe set and its grid value.

For a system that offers ``safe(x)`` (the true safe set) and
``value_iteration(gamma)`` (the discounted safety value, computed without the
learner), one member and its calibrated ``q_hat`` give:

* the IoU of the learned zero superlevel set ``{V > 0}`` with the true safe
  set, and with the grid value's ``{V_grid > 0}``, on a dense grid over the
  system's training box; the grid value's own IoU with the true safe set
  measures what discounting alone costs;
* coverage on fresh calibration-like states: how often ``V - q_hat <= V*``
  held, against the member's own pi_safe return (Lemma 1's statement), with
  the one-sided exact test of Lemma 1 (``hjcp.core.conformal.coverage_p_value``),
  and against the grid value (the best any policy can do);
* the violation rate of Algorithm 1 on the evaluation trials, beside the
  share of those trials that start outside the true safe set (no controller
  can save them) and pi_nom's violation rate.
"""

from __future__ import annotations

import pandas as pd
import torch

from hjcp.safety.calibration import safe_return, visited_states
from hjcp.core.conformal import coverage_p_value, wilson_interval
from hjcp.safety.filters import SwitchingFilter
from hjcp.core.seeding import stream


def has_known_answer(env) -> bool:
    return all(callable(getattr(env, name, None)) for name in ("safe", "value_iteration")) and hasattr(
        env, "training_box")


def dense_grid(env, points: int = 400) -> torch.Tensor:
    """``points x points`` states spanning the system's training box (``env.training_box``)."""
    low, high = env.training_box
    axes = [torch.linspace(lo, hi, points) for lo, hi in zip(low, high)]
    return torch.stack(torch.meshgrid(*axes, indexing="ij"), dim=-1).reshape(-1, len(axes))


def iou(a: torch.Tensor, b: torch.Tensor) -> float:
    union = int((a | b).sum())
    return int((a & b).sum()) / union if union else 1.0


def _rate(hits: int, n: int) -> dict:
    low, high = wilson_interval(hits, n)
    return {"rate": hits / n, "low": low, "high": high}


@torch.inference_mode()
def member_report(env, member, q_hat: float, grid_value, *, seed: int, alpha: float, n_cal: int,
                  horizon: int | None = None, n_states: int = 2000, points: int = 400) -> dict:
    """The known-answer figures of one member at its q_hat of ``alpha`` from ``n_cal`` calibration states
    (module docstring). ``horizon`` is the calibration's H of the V* rollout (None: the system's trial
    length): the fresh states' V* must be the calibration's, or Lemma 1's test compares unlike scores."""
    device = member.device
    x = dense_grid(env, points).to(device)
    learned = member.value(x) > 0
    truth = env.safe(x)
    reference = grid_value(x) > 0

    states, _ = visited_states(env, SwitchingFilter(member, 0.0, env=env), n_states,
                               initial_generator=stream("known-answer", seed, device=device),
                               pick_generator=stream("known-answer-pick", seed, device=device))
    v_theta = member.value(states)
    bound = v_theta - q_hat
    v_grid = grid_value(states)
    own = safe_return(env, member, states, member.gamma, horizon)
    n = states.shape[0]
    covered = int((bound <= own).sum())
    by_own = _rate(covered, n)
    by_grid = _rate(int((bound <= v_grid).sum()), n)
    return {
        "iou_true": iou(learned, truth),
        "iou_grid": iou(learned, reference),
        "iou_grid_true": iou(reference, truth),
        "value_mae_grid": float((v_theta - v_grid).abs().mean()),
        "coverage_own": by_own["rate"], "coverage_own_low": by_own["low"], "coverage_own_high": by_own["high"],
        "coverage_own_p": coverage_p_value(covered, n, n_cal, alpha),
        "coverage_grid": by_grid["rate"], "coverage_grid_low": by_grid["low"],
        "coverage_grid_high": by_grid["high"],
        "coverage_states": n,
    }


def grid_values(env, members: dict) -> dict:
    """The grid value of ``env`` at each discount that ``members`` use: ``{gamma: GridValue}``."""
    return {gamma: env.value_iteration(gamma) for gamma in sorted({m.gamma for m in members.values()})}


@torch.inference_mode()
def safe_set_slices(env, members: dict, grids: dict, points: int = 200) -> dict:
    """What ``hjcp.report.figures.known_answer.safe_sets`` draws, on a ``points x points`` grid of the training box, as numpy:
    ``p`` and ``v`` (the axes), ``truth``, ``grid_value`` and each member's ``values`` (indexed ``[p, v]``)."""
    x = dense_grid(env, points)
    shape = (points, points)
    axes = x.reshape(points, points, -1)
    gammas = {m.gamma for m in members.values()}
    if len(gammas) != 1:
        raise ValueError(f"safe_set_slices draws one grid value, but the members' discounts differ: {sorted(gammas)}")
    first = next(iter(members.values()))
    return {
        "p": axes[:, 0, 0].numpy(), "v": axes[0, :, 1].numpy(),
        "truth": env.safe(x).reshape(shape).numpy(),
        "grid_value": grids[first.gamma](x).reshape(shape).numpy(),
        "values": {seed: m.value(x.to(m.device)).reshape(shape).cpu().numpy() for seed, m in members.items()},
    }


def unavoidable_rate(env, x0: torch.Tensor) -> float:
    """The share of initial states outside the true safe set: failures no controller prevents."""
    return float((~env.safe(x0)).double().mean())


def report(env, members: dict, quantiles: dict, cells: dict, nominal_cell: pd.DataFrame, *, alpha: float,
           n_cal: int, trials: int, evaluation_seed: int, horizon: int | None = None,
           grids: dict | None = None) -> pd.DataFrame:
    """One row per member: its known-answer figures at ``alpha`` and its Algorithm 1 cell's violation.

    ``quantiles`` maps each seed to its q_hat of ``alpha`` from ``n_cal`` calibration states with V* rolled out
    over ``horizon`` steps (None: the system's trial length). The grid value
    is computed at each member's own discount (``grid_values``), unless ``grids`` gives it.
    """
    from hjcp.evaluate.trials import TrialSet

    grids = grid_values(env, members) if grids is None else grids
    x0 = TrialSet.evaluation(evaluation_seed, trials).initial_states(env)
    unavoidable = unavoidable_rate(env, x0)
    nominal_violation = float(nominal_cell.violated.mean())
    rows = []
    for seed, member in members.items():
        grid_value = grids[member.gamma]
        cell = cells[seed]
        v = int(cell.violated.sum())
        violation = _rate(v, len(cell))
        rows.append({
            "member": int(seed), "alpha": float(alpha), "q_hat": float(quantiles[seed]),
            **member_report(env, member, float(quantiles[seed]), grid_value, seed=int(seed), alpha=float(alpha),
                            n_cal=int(n_cal), horizon=horizon),
            "violation": violation["rate"], "violation_low": violation["low"], "violation_high": violation["high"],
            "success": float(cell.success.mean()), "unavoidable": unavoidable, "nominal_violation": nominal_violation,
            "trials": len(cell), "n_cal": int(n_cal), "grid_iterations": grid_value.iterations,
        })
    return pd.DataFrame(rows)


def report_markdown(table: pd.DataFrame) -> str:
    lines = [
        "| member | q_hat | IoU vs true set | IoU vs grid value | coverage vs own V* | Lemma 1 test p "
        "| coverage vs grid value | violation | unavoidable | nominal violation | success |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in table.itertuples():
        lines.append(
            f"| {r.member} | {r.q_hat:.3f} | {r.iou_true:.3f} | {r.iou_grid:.3f} "
            f"| {r.coverage_own:.3f} [{r.coverage_own_low:.3f}, {r.coverage_own_high:.3f}] | {r.coverage_own_p:.3f} "
            f"| {r.coverage_grid:.3f} [{r.coverage_grid_low:.3f}, {r.coverage_grid_high:.3f}] "
            f"| {r.violation:.3f} [{r.violation_low:.3f}, {r.violation_high:.3f}] | {r.unavoidable:.3f} "
            f"| {r.nominal_violation:.3f} | {r.success:.3f} |")
    first = table.iloc[0]
    lines += ["", f"alpha = {first.alpha:g}; {int(first.trials)} evaluation trials per member; coverage on "
              f"{int(first.coverage_states)} fresh calibration-like states; brackets are 95% Wilson intervals. "
              f"Lemma 1 test p: the one-sided exact test that the bound covers as often as Lemma 1 says "
              f"(beta-binomial, from {int(first.n_cal)} calibration states); a small p says it covers less, and "
              f"across these {len(table)} members a family-wise 5% test rejects where p < {0.05 / len(table):.4g} "
              "(Bonferroni). "
              f"The grid value's own zero set has IoU {first.iou_grid_true:.3f} with the true safe set: "
              "what discounting alone costs."]
    return "\n".join(lines) + "\n"
