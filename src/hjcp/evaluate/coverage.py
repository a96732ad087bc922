"""Coverage audit: how often the conformal bound that let pi_nom act actually held.

Lemma 1 promises ``P(V*(x) >= V(x) - q_hat) >= 1 - alpha`` for states drawn
like the calibration set (one visited state of a q = 0 switching trajectory).
The filter applies the bound elsewhere: at ``x_next = f(x, pi_nom(x))`` under
the deployed q_hat. This module measures both:

* (a) on fresh calibration-like states, coverage is the share of their scores
  ``max(0, V - V*)`` at most q_hat;
* (b) at deployment, one step per trial on which pi_nom acted is drawn
  uniformly; its next state is ``x_next`` (pi_nom acted, so it is the state the
  trial visited next), and the bound checked is that of the member whose bound
  released pi_nom (the argmax member for an ensemble), against that member's
  own V* from its pi_safe. In the workflow these are the evaluation trials:
  the evaluate stage records each cell's rollout and writes its (b) states
  (``DeploymentStates.to_frame``), so the audit reruns no filter.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from hjcp.core.conformal import conformal_quantile, wilson_interval

# The audit's rollouts import torch inside the functions: the coverage summary and figure jobs read
# AUDIT_COLUMNS and audit_markdown only, and a job that imports torch pays 2 to 3 s for it.
if TYPE_CHECKING:
    import pandas as pd
    import torch

    from hjcp.safety.filters import EnsembleFilter


AUDIT_COLUMNS = ("policy", "kind", "mode", "strategy", "alpha", "target", "q_hat", "n_cal", "fresh", "fresh_low",
                 "fresh_high", "fresh_n", "deployed", "deployed_low", "deployed_high", "deployed_n")


@dataclass(frozen=True)
class Coverage:
    covered: int
    n: int

    @property
    def rate(self) -> float:
        return self.covered / self.n if self.n else float("nan")

    @property
    def interval(self) -> tuple[float, float]:
        return wilson_interval(self.covered, self.n)


def fresh_coverage(scores, q_hat: float) -> Coverage:
    """(a): the share of fresh calibration-like scores that the bound covers (``score <= q_hat``)."""
    s = np.asarray(scores, dtype=float)
    return Coverage(int((s <= q_hat).sum()), int(s.size))


# The stream of (b)'s uniform draw of one nominal step per trial; a fresh generator for each cell.
PICK_STREAM = "coverage-deployment-pick"


DEPLOYMENT_COLUMNS = ("trial", "step", "member")


def deployment_columns(state_dim: int) -> list[str]:
    """Every column of a deployment-state file: ``DEPLOYMENT_COLUMNS``, then the state's coordinates."""
    return [*DEPLOYMENT_COLUMNS, *(f"x{i}" for i in range(int(state_dim)))]


@dataclass(frozen=True)
class DeploymentStates:
    """(b)'s states of one deployed filter: per trial with a nominal step, one such step drawn uniformly.

    ``x_next`` is the state after step ``step`` of trial ``trial`` (pi_nom acted there, so it is the next state
    the trial visited) and ``member`` the index, in the filter's members, of the member whose bound released
    pi_nom there (the argmax of the bounds)."""

    x_next: torch.Tensor
    member: torch.Tensor
    trial: torch.Tensor
    step: torch.Tensor

    def __len__(self) -> int:
        return int(self.x_next.shape[0])

    def to_frame(self, seeds) -> pd.DataFrame:
        """One row per state: its trial, step, the releasing member's seed and the state's coordinates."""
        import pandas as pd

        x = self.x_next.double().cpu().numpy()
        seeds = np.asarray([int(s) for s in seeds])
        values = [self.trial.cpu().numpy(), self.step.cpu().numpy(), seeds[self.member.cpu().numpy()], *x.T]
        return pd.DataFrame(dict(zip(deployment_columns(x.shape[1]), values)))


def deployment_from_frame(frame, state_dim: int, device="cpu", dtype=None):
    """``(x_next, seeds)`` of a frame that ``DeploymentStates.to_frame`` wrote: the states (in ``dtype``,
    default float32, the workflow's: its CSV text holds them exactly) and the seed of the member whose bound
    released pi_nom at each."""
    import torch

    columns = deployment_columns(state_dim)
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise ValueError(f"deployment states lack columns {missing}")
    x = torch.as_tensor(frame[columns[len(DEPLOYMENT_COLUMNS):]].to_numpy(dtype=float), dtype=dtype or torch.float32,
                        device=device)
    return x, [int(s) for s in frame.member]


def pick_deployment_states(filt: EnsembleFilter, out, generator: torch.Generator) -> DeploymentStates:
    """(b)'s states from a rollout of ``filt`` recorded with ``simulate(..., record=True)``."""
    import torch

    if out.states is None or out.sources is None:
        raise ValueError("the coverage audit needs a rollout recorded with simulate(..., record=True)")
    from hjcp.safety.closed_loop import pick_release_steps

    with torch.inference_mode():
        trials, t = pick_release_steps(out.sources, generator)
        x_next = out.states[t + 1, trials]
        member = filt.lower_bounds(x_next).argmax(0)
    return DeploymentStates(x_next, member, trials, t)


def deployment_states(env, filt: EnsembleFilter, x0: torch.Tensor, generator: torch.Generator):
    """(b)'s states of ``filt`` deployed from ``x0``: ``(x_next, member, trial, step)`` of
    ``pick_deployment_states``."""
    import torch

    from hjcp.core.rollout import simulate

    with torch.inference_mode():
        out = simulate(env, filt, x0, record=True)
    s = pick_deployment_states(filt, out, generator)
    return s.x_next, s.member, s.trial, s.step


class SafeReturns:
    """``V*_j(x)`` of each member and state, computed once (``hjcp.safety.calibration.safe_return``).

    An audit asks for the same states again and again: ``single`` and ``multiple`` deploy at the same states
    wherever no member has to act, and the full ensemble, which one member nearly always releases, at that
    member's. A state is the same when its bytes are. Each row's rollout is its own, so a remembered V* is the
    value of a new rollout from that state up to rounding: a CPU matmul can round a row's last bit differently
    in another batch (with torch 2.13's CPU build: batches of 1 to 3 rows, and the critic's one-output layer on
    the last ``rows % 4`` rows). On the default run's 119,495 (b) states, 60% of them remembered, the audit's
    files came out byte for byte as with one V* rollout per policy and alpha.
    """

    def __init__(self, env, horizon: int | None = None):
        self.env, self.horizon = env, horizon
        # member -> state bytes -> V*; keyed by the member object itself (identity), which the cache keeps alive,
        # so that a new member never finds a collected one's values under a reused id
        self._known: dict[object, dict[bytes, float]] = {}
        self.asked = self.computed = 0

    def __call__(self, member, x: torch.Tensor) -> torch.Tensor:
        import torch

        from hjcp.safety.calibration import safe_return

        known = self._known.setdefault(member, {})
        keys = [row.tobytes() for row in x.detach().cpu().numpy()]
        first: dict[bytes, int] = {}
        for i, key in enumerate(keys):
            if key not in known and key not in first:
                first[key] = i
        if first:
            rows = torch.as_tensor(list(first.values()), dtype=torch.long, device=x.device)
            values = safe_return(self.env, member, x[rows], member.gamma, self.horizon)
            known.update(zip(first, values.tolist()))
        self.asked += len(keys)
        self.computed += len(first)
        return torch.as_tensor([known[key] for key in keys], dtype=x.dtype, device=x.device)


def states_coverage(env, members, quantiles, x_next: torch.Tensor, member: torch.Tensor,
                    horizon: int | None = None, v_star: SafeReturns | None = None) -> Coverage:
    """(b) on given states: the share whose releasing bound ``V_j - q_j <= V*_j`` held, ``j = member`` of each
    state (an index into ``members`` and ``quantiles``), with ``V*_j`` from member j's own pi_safe (from
    ``v_star``, which may remember them across calls; ``horizon`` sets the rollout's only when ``v_star`` is
    None, since a ``SafeReturns`` has its own)."""
    import torch

    v_star = v_star or SafeReturns(env, horizon)
    covered = 0
    with torch.inference_mode():
        for j, (m, q) in enumerate(zip(members, quantiles)):
            rows = (member == j).nonzero().squeeze(1)
            if rows.numel():
                x = x_next[rows]
                covered += int((m.value(x) - q <= v_star(m, x)).sum())
    return Coverage(covered, int(x_next.shape[0]))


def deployment_coverage(env, filt: EnsembleFilter, x0: torch.Tensor, generator: torch.Generator,
                        horizon: int | None = None) -> Coverage:
    """(b): the share of deployed ``x_next`` states whose releasing bound ``V_j - q_j <= V*_j`` held."""
    x_next, member, _, _ = deployment_states(env, filt, x0, generator)
    return states_coverage(env, filt.members, filt.quantiles, x_next, member, horizon)


def ensemble_fresh_coverage(fresh_residuals, quantiles) -> Coverage:
    """(a) for an ensemble: the share of its own fresh calibration-like states where every member's bound
    ``V_j - q_j <= V*_j`` holds at once (``fresh_residuals``: ``(n, M)`` of ``V_j - V*_j``)."""
    r = np.asarray(fresh_residuals, dtype=float)
    held = (r <= np.asarray(quantiles, dtype=float)[None, :]).all(axis=1)
    return Coverage(int(held.sum()), int(held.size))


def audit(env, members: dict, scores: dict, fresh_scores: dict, alpha: float, deployed, *,
          joint=None, fresh_residuals=None, strategies=("multiple",), modes=None,
          v_star: SafeReturns | None = None, stored=None, paper_rows: bool = True) -> list[dict]:
    """Coverage at one alpha, (a) and (b), for every member (Algorithm 1) and the ensemble of all of
    ``members`` under every calibration mode of ``modes`` (default: all of ``hjcp.safety.modes.MODES``)
    and strategy.

    ``scores`` are each member's calibration scores, ``fresh_scores`` its scores on fresh calibration-like
    states; ``joint`` and ``fresh_residuals`` (the ensemble's own fresh states) serve the joint mode and the
    ensemble's (a). Modes whose inputs are missing are left out. ``deployed(name)`` gives the (b) states of the
    controller of that workflow name (``member3``, ``ensemble1-5_multiple_joint``) as ``(x_next, seed)``: each
    state and the seed of the member whose bound released pi_nom there, as the evaluate stage writes them.
    ``v_star`` gives the V* of (b)'s states; pass one ``SafeReturns`` to audits that share states.
    ``stored(spec, alpha) -> (quantiles, n)`` reads the quantiles of a mode calibrated by rollouts (its file)
    and the number of states behind them; without it such modes are left out. Each row's ``n_cal`` is the
    size of the calibration set behind its quantiles, which the summary's exact tests take (0: a fixed
    bound). ``paper_rows`` False leaves out the members in the paper's mode (an audit of other modes only).
    """
    import torch

    from hjcp.safety.modes import MODES, PAPER_MODE, fixed_modes
    from hjcp.evaluate.names import ControllerSpec

    seeds = list(members)
    rows = []
    v_star = v_star or SafeReturns(env)

    def row(spec, quantiles, fresh: Coverage | None, n_cal: int):
        x_next, releasing = deployed(spec.name)
        index = {int(s): j for j, s in enumerate(spec.members)}
        unknown = sorted(set(int(s) for s in releasing) - set(index))
        if unknown:
            raise ValueError(f"{spec.name}: its deployment states name members {unknown} outside {list(spec.members)}")
        member = torch.as_tensor([index[int(s)] for s in releasing], dtype=torch.long, device=x_next.device)
        b = states_coverage(env, [members[s] for s in spec.members], quantiles, x_next, member, v_star=v_star)
        policy = replace(spec, mode=PAPER_MODE).name  # the mode has a column of its own
        out = {"policy": policy, "kind": spec.kind, "mode": spec.mode, "strategy": spec.strategy,
               "alpha": float(alpha), "target": 1 - float(alpha),
               "q_hat": quantiles[0] if len(quantiles) == 1 else float("nan"), "n_cal": int(n_cal)}
        for name, c in (("fresh", fresh), ("deployed", b)):
            low, high = c.interval if c is not None else (float("nan"), float("nan"))
            out.update({name: c.rate if c is not None else float("nan"), f"{name}_low": low, f"{name}_high": high,
                        f"{name}_n": c.n if c is not None else 0})
        rows.append(out)

    modes = fixed_modes() if modes is None else list(modes)
    for s in seeds if paper_rows else []:
        q = conformal_quantile(scores[s], alpha)
        row(ControllerSpec("member", (s,)), [q], fresh_coverage(fresh_scores[s], q), len(scores[s]))
    for mode in modes:
        if mode == PAPER_MODE or not MODES[mode].for_members or stored is None:
            continue
        for s in seeds:
            spec = ControllerSpec("member", (s,), mode=mode)
            (q,), n = stored(spec, alpha)
            row(spec, [q], fresh_coverage(fresh_scores[s], q), n)
    if len(seeds) > 1:
        for mode in modes:
            m = MODES[mode]
            if (m.needs_joint and joint is None) or (m.closed_loop and stored is None):
                continue
            if m.closed_loop:
                qs, n = stored(ControllerSpec("ensemble", tuple(seeds), strategies[0], mode), alpha)
            else:
                qs = m([scores[s] for s in seeds], joint, alpha)
                n = m.calibration_size([scores[s] for s in seeds], joint)
            fresh = ensemble_fresh_coverage(fresh_residuals, qs) if fresh_residuals is not None else None
            for strategy in strategies:
                row(ControllerSpec("ensemble", tuple(seeds), strategy, mode), qs, fresh, n)
    return rows


def audit_policies(seeds, strategies, modes, paper_rows: bool = True) -> list[str]:
    """The workflow names of the controllers that ``audit`` reads (b) states of, in its order."""
    from hjcp.safety.modes import MODES, PAPER_MODE, fixed_modes
    from hjcp.evaluate.names import ControllerSpec

    modes = fixed_modes() if modes is None else list(modes)
    names = [ControllerSpec("member", (int(s),)).name for s in seeds] if paper_rows else []
    names += [ControllerSpec("member", (int(s),), mode=m).name for m in modes
              if m != PAPER_MODE and MODES[m].for_members for s in seeds]
    if len(seeds) > 1:
        names += [ControllerSpec("ensemble", tuple(int(s) for s in seeds), st, m).name
                  for m in modes for st in strategies]
    return names


TEST_LEVEL = 0.05  # family-wise, over one policy's alphas (Holm)
TEST_POWER = 0.8
TEST_COLUMNS = ("fresh_p", "fresh_p_holm", "deployed_p", "deployed_p_holm", "deployed_rejected",
                "deployed_detectable")


def coverage_tests(table, level: float = TEST_LEVEL, power: float = TEST_POWER):
    """``table`` (audit rows, every alpha) with the exact one-sided tests of "coverage >= 1 - alpha".

    Per row and kind, (a) and (b): the p-value of ``hjcp.core.inference.coverage_test`` under Lemma 1's law
    for the row's calibration size ``n_cal``; Holm's adjustment over the alphas of one policy, mode and
    strategy; whether (b) is rejected at family-wise ``level``; and the smallest shortfall of (b) below
    1 - alpha that the test detects with probability ``power`` at its number of states, at Holm's strictest
    step (``level`` over the number of alphas), so a row that is not rejected says what it could have seen."""
    from hjcp.core.inference import coverage_test, detectable_shortfall, holm

    def calibration_size(r):  # a quantile with no states behind it (a closed loop that never released) is fixed
        return int(r.n_cal) if r.n_cal >= 1 else None

    out = table.copy()
    for kind in ("fresh", "deployed"):
        out[f"{kind}_p"] = [
            float("nan") if r[f"{kind}_n"] == 0 or np.isnan(r[kind]) else
            coverage_test(int(round(r[kind] * r[f"{kind}_n"])), int(r[f"{kind}_n"]), float(r.alpha),
                          calibration_size(r))
            for _, r in out.iterrows()]
        out[f"{kind}_p_holm"] = np.nan
    for _, g in out.groupby(["policy", "mode", "strategy"], sort=False, dropna=False):
        for kind in ("fresh", "deployed"):
            tested = g[f"{kind}_p"].dropna()
            if len(tested):
                out.loc[tested.index, f"{kind}_p_holm"] = holm(tested.to_numpy())
    out["deployed_rejected"] = out.deployed_p_holm <= level
    k = out.groupby(["policy", "mode", "strategy"], sort=False, dropna=False).alpha.transform("size")
    out["deployed_detectable"] = [
        float("nan") if r.deployed_n == 0 else
        detectable_shortfall(int(r.deployed_n), float(r.alpha), level / int(m), power, n_cal=calibration_size(r))
        for (_, r), m in zip(out.iterrows(), k)]
    return out


def holds_everywhere(table) -> "pd.DataFrame":
    """Per policy, mode and strategy: at how many alphas (b) was tested, and at how many it was rejected."""
    t = table[table.deployed_n > 0]
    return (t.groupby(["policy", "mode", "strategy"], sort=False, dropna=False)
            .agg(alphas=("alpha", "size"), rejected=("deployed_rejected", "sum"))
            .reset_index())


def audit_markdown(table, alpha: float) -> str:
    """The audit at one alpha: (a) and (b) with intervals and their exact tests, and per policy how many
    alphas' (b) tests reject after Holm."""
    rows = table[np.isclose(table.alpha, alpha)]
    counts = sorted(set(table.groupby(["policy", "mode", "strategy"], dropna=False).alpha.nunique()))
    over = (f"the {counts[0]} alphas of each policy" if len(counts) == 1 else
            f"each policy's alphas ({', '.join(map(str, counts[:-1]))} or {counts[-1]})")
    lines = [f"Coverage of the bound that released pi_nom, alpha = {alpha:g} (target {1 - alpha:g}); 95% Wilson "
             "intervals. (a) fresh calibration-like states (an ensemble's: its own q = 0 rollouts, every bound at "
             "once); (b) one deployed x_next per trial where pi_nom acted, the releasing member's bound. p: the "
             "one-sided exact test of coverage >= 1 - alpha (Lemma 1's beta-binomial law for the calibration set "
             f"of n_cal states), Holm-adjusted over {over}; rejected at "
             f"family-wise {TEST_LEVEL:g}. Detectable: the shortfall of (b) that the test finds with "
             f"{TEST_POWER:.0%} power at Holm's strictest step.", "",
             "| policy | mode | (a) fresh | (a) p (Holm) | (b) deployed | (b) states | (b) p (Holm) | (b) verdict "
             "| detectable |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows.itertuples():
        fresh = "-" if np.isnan(r.fresh) else f"{r.fresh:.3f} [{r.fresh_low:.3f}, {r.fresh_high:.3f}]"
        fresh_p = "-" if np.isnan(r.fresh_p_holm) else f"{r.fresh_p_holm:.3g}"
        if r.deployed_n == 0:  # pi_nom never acted: no bound released it, so there is nothing to audit
            deployed, p, verdict, detectable = "-", "-", "no nominal step", "-"
        else:
            deployed = f"{r.deployed:.3f} [{r.deployed_low:.3f}, {r.deployed_high:.3f}]"
            p = f"{r.deployed_p_holm:.3g}"
            verdict = "rejected" if r.deployed_rejected else "not rejected"
            detectable = "-" if np.isnan(r.deployed_detectable) else f"{r.deployed_detectable:.3f}"
        lines.append(f"| {r.policy} | {r.mode} | {fresh} | {fresh_p} | {deployed} | {int(r.deployed_n)} | {p} "
                     f"| {verdict} | {detectable} |")
    lines += ["", "Over every alpha: the alphas at which (b)'s test rejects coverage >= 1 - alpha after Holm.", "",
              "| policy | mode | strategy | alphas tested | rejected |", "|---|---|---|---|---|"]
    for r in holds_everywhere(table).itertuples():
        strategy = r.strategy if isinstance(r.strategy, str) and r.strategy else "-"
        lines.append(f"| {r.policy} | {r.mode} | {strategy} | {int(r.alphas)} | {int(r.rejected)} |")
    return "\n".join(lines) + "\n"
