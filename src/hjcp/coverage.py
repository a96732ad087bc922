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
  own V* from its pi_safe.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hjcp.conformal import conformal_quantile, wilson_interval
from hjcp.evaluation import subset_label

# The audit's rollouts import torch inside the functions: the coverage summary and figure jobs read
# AUDIT_COLUMNS and audit_markdown only, and a job that imports torch pays 2 to 3 s for it.
if TYPE_CHECKING:
    import torch

    from hjcp.filters import EnsembleFilter


AUDIT_COLUMNS = ("policy", "kind", "mode", "strategy", "alpha", "target", "q_hat", "fresh", "fresh_low",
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


def deployment_states(env, filt: EnsembleFilter, x0: torch.Tensor, generator: torch.Generator):
    """(b)'s states: per trial with a nominal step, one such step drawn uniformly; its ``x_next`` and the member
    whose bound released pi_nom there. Returns ``(x_next, member, trial, step)``: ``x_next`` is the state after
    step ``step`` of trial ``trial``."""
    import torch

    from hjcp.controller import NOMINAL
    from hjcp.rollout import simulate

    with torch.inference_mode():
        out = simulate(env, filt, x0, record=True)
        nominal = (out.sources == NOMINAL)  # (horizon, n); ENDED steps are not NOMINAL
        counts = nominal.sum(0)
        trials = (counts > 0).nonzero().squeeze(1)
        u = torch.rand(trials.numel(), generator=generator, device=generator.device, dtype=torch.float64)
        pick = (u * counts[trials].double().to(u.device)).long().to(x0.device)  # the pick-th nominal step
        rank = nominal[:, trials].long().cumsum(0) - 1
        t = ((rank == pick[None]) & nominal[:, trials]).float().argmax(0)
        x_next = out.states[t + 1, trials]
        member = filt.lower_bounds(x_next).argmax(0)
    return x_next, member, trials, t


def deployment_coverage(env, filt: EnsembleFilter, x0: torch.Tensor, generator: torch.Generator,
                        horizon: int | None = None) -> Coverage:
    """(b): the share of deployed ``x_next`` states whose releasing bound ``V_j - q_j <= V*_j`` held."""
    import torch

    from hjcp.calibration import safe_return

    with torch.inference_mode():
        x_next, member, _, _ = deployment_states(env, filt, x0, generator)
        covered = 0
        for j, (m, q) in enumerate(zip(filt.members, filt.quantiles)):
            rows = (member == j).nonzero().squeeze(1)
            if rows.numel():
                x = x_next[rows]
                v_star = safe_return(env, m, x, m.gamma, horizon)
                covered += int((m.value(x) - q <= v_star).sum())
    return Coverage(covered, int(x_next.shape[0]))


def ensemble_fresh_coverage(fresh_residuals, quantiles) -> Coverage:
    """(a) for an ensemble: the share of its own fresh calibration-like states where every member's bound
    ``V_j - q_j <= V*_j`` holds at once (``fresh_residuals``: ``(n, M)`` of ``V_j - V*_j``)."""
    r = np.asarray(fresh_residuals, dtype=float)
    held = (r <= np.asarray(quantiles, dtype=float)[None, :]).all(axis=1)
    return Coverage(int(held.sum()), int(held.size))


def audit(env, members: dict, scores: dict, fresh_scores: dict, alpha: float, x0: torch.Tensor, *,
          joint=None, fresh_residuals=None, strategies=("multiple",), modes=None,
          pick_seed: int = 0) -> list[dict]:
    """Coverage at one alpha, (a) and (b), for every member (Algorithm 1) and the ensemble of all of
    ``members`` under every calibration mode of ``modes`` (default: all of ``hjcp.ensemble_calibration.MODES``)
    and strategy.

    ``scores`` are each member's calibration scores, ``fresh_scores`` its scores on fresh calibration-like
    states; ``joint`` and ``fresh_residuals`` (the ensemble's own fresh states) serve the joint mode and the
    ensemble's (a). Modes whose inputs are missing are left out. Every deployment starts from ``x0``.
    """
    from hjcp.ensemble_calibration import MODES
    from hjcp.filters import EnsembleFilter
    from hjcp.seeding import stream

    seeds = list(members)
    device = x0.device
    rows = []

    def row(policy, kind, mode, strategy, quantiles, fresh: Coverage | None, filt):
        b = deployment_coverage(env, filt, x0, stream("coverage-deployment-pick", pick_seed, device=device))
        out = {"policy": policy, "kind": kind, "mode": mode, "strategy": strategy, "alpha": float(alpha),
               "target": 1 - float(alpha), "q_hat": quantiles[0] if len(quantiles) == 1 else float("nan")}
        for name, c in (("fresh", fresh), ("deployed", b)):
            low, high = c.interval if c is not None else (float("nan"), float("nan"))
            out.update({name: c.rate if c is not None else float("nan"), f"{name}_low": low, f"{name}_high": high,
                        f"{name}_n": c.n if c is not None else 0})
        rows.append(out)

    for s in seeds:
        q = conformal_quantile(scores[s], alpha)
        row(f"member{s}", "member", "per_member", "", [q], fresh_coverage(fresh_scores[s], q),
            EnsembleFilter([members[s]], [q], env=env))
    if len(seeds) > 1:
        label = "ensemble" + subset_label(seeds)
        for mode in modes or MODES:
            if MODES[mode].needs_joint and joint is None:
                continue
            qs = MODES[mode]([scores[s] for s in seeds], joint, alpha)
            fresh = ensemble_fresh_coverage(fresh_residuals, qs) if fresh_residuals is not None else None
            for strategy in strategies:
                row(f"{label}_{strategy}", "ensemble", mode, strategy, qs, fresh,
                    EnsembleFilter([members[s] for s in seeds], qs, strategy, env=env))
    return rows



def audit_markdown(table, alpha: float) -> str:
    """The audit at one alpha: (a) and (b) with intervals, and whether each interval reaches 1 - alpha."""
    rows = table[np.isclose(table.alpha, alpha)]
    lines = [f"Coverage of the bound that released pi_nom, alpha = {alpha:g} (target {1 - alpha:g}); 95% Wilson "
             "intervals. (a) fresh calibration-like states (an ensemble's: its own q = 0 rollouts, every bound at "
             "once); (b) one deployed x_next per trial where pi_nom acted, the releasing member's bound.", "",
             "| policy | mode | (a) fresh | (b) deployed | (b) states | (b) reaches 1 - alpha |",
             "|---|---|---|---|---|---|"]
    for r in rows.itertuples():
        fresh = "-" if np.isnan(r.fresh) else f"{r.fresh:.3f} [{r.fresh_low:.3f}, {r.fresh_high:.3f}]"
        if r.deployed_n == 0:  # pi_nom never acted: no bound released it, so there is nothing to audit
            deployed, reaches = "-", "no nominal step"
        else:
            deployed = f"{r.deployed:.3f} [{r.deployed_low:.3f}, {r.deployed_high:.3f}]"
            reaches = "yes" if r.deployed_high >= r.target else f"no (by {r.target - r.deployed_high:.3f})"
        lines.append(f"| {r.policy} | {r.mode} | {fresh} | {deployed} | {int(r.deployed_n)} | {reaches} |")
    return "\n".join(lines) + "\n"
