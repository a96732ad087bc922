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

import numpy as np
import torch

from hjcp.calibration import safe_return
from hjcp.conformal import wilson_interval
from hjcp.controller import NOMINAL
from hjcp.filters import EnsembleFilter
from hjcp.rollout import simulate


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


@torch.inference_mode()
def deployment_states(env, filt: EnsembleFilter, x0: torch.Tensor, generator: torch.Generator):
    """(b)'s states: per trial with a nominal step, one such step drawn uniformly; its ``x_next`` and the member
    whose bound released pi_nom there. Returns ``(x_next, member, trial, step)``: ``x_next`` is the state after
    step ``step`` of trial ``trial``."""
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


@torch.inference_mode()
def deployment_coverage(env, filt: EnsembleFilter, x0: torch.Tensor, generator: torch.Generator,
                        horizon: int = 200) -> Coverage:
    """(b): the share of deployed ``x_next`` states whose releasing bound ``V_j - q_j <= V*_j`` held."""
    x_next, member, _, _ = deployment_states(env, filt, x0, generator)
    covered = 0
    for j, (m, q) in enumerate(zip(filt.members, filt.quantiles)):
        rows = (member == j).nonzero().squeeze(1)
        if rows.numel():
            x = x_next[rows]
            v_star = safe_return(env, m, x, m.gamma, horizon)
            covered += int((m.value(x) - q <= v_star).sum())
    return Coverage(covered, int(x_next.shape[0]))
