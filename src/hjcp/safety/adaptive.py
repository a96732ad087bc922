"""The adaptive mode: the threshold moves online, from the errors of the bound that the running filter observes.

Every other mode fixes its threshold before deployment. Here the filter starts from the open-loop threshold
``q_1`` (the paper's quantile for one member; the joint mode's multiplier of the scales ``sigma_j`` for an
ensemble) and, as trials run, tracks a quantile of the scores it meets (quantile tracking, the P part of
conformal PID control; Angelopoulos, Candès and Tibshirani, 2023, after Gibbs and Candès, 2021).

**What an error is.** The bound fails at a state ``x'`` where pi_nom was released when ``V*(x') < V(x') - q``
(for an ensemble, when some member's bound ``V_j(x') - sigma_j q`` exceeds ``V*_j(x')``: every bound at once, as
in ``hjcp.safety.closed_loop``); with the score ``s(x') = max(0, max_j (V_j - V*_j) / sigma_j)`` that is
``s(x') > q``. A simulator observes it by rolling pi_safe out from ``x'`` (``safe_return``). Each trial
contributes one release state, drawn uniformly among its nominal steps (the release law ``P_q`` of the
closed-loop modes), so the errors are a subsample of the releases.

**When an error is known, and how it enters.** Trials run in batches of ``batch``, in a fixed order. The
threshold is constant within a batch. When a batch has ended, the pi_safe rollouts from its release states give
its errors ``E_k`` out of ``N_k`` release states, and before the next batch starts

    q_{k+1} = q_k + eta (E_k - alpha N_k),    eta = step * sigma,

with ``sigma`` the scale of the scores (a member's: the standard deviation of its calibration residuals
``V - V*``; the ensemble's threshold is a multiplier of its scales already, so ``sigma = 1``). Feedback is
delayed by up to one batch, and no update uses an error that would not be known by then. A threshold at which
pi_nom is never released scores no state, so it observes nothing and stays where it is.

**What it guarantees.** For any sequence of scores in ``[L, B]`` with ``q_1`` in ``[L, B]`` (adversarial,
drifting, dependent on the thresholds themselves), the miscoverage over all ``N = sum N_k`` release states
after the last batch satisfies, deterministically,

    |E / N - alpha| <= (B - L + eta n_max) / (eta N),        n_max = max_k N_k,

because the sum telescopes, ``q_{K+1} - q_1 = eta (E - alpha N)``, and the iterate stays in
``[L - eta alpha n_max, B + eta (1 - alpha) n_max]`` (above ``B`` no state errs, so q falls; below ``L`` every
state errs, so q rises). The radius a run reports takes ``B`` and ``L`` as the largest and the smallest of
``q_1`` and the scores it observed (the scores are ``>= 0``, so ``L >= 0``), and holds at the end of each batch,
not within one. With ``step = 0`` the threshold stays at ``q_1``: the fixed open-loop filter. The bound is about
the running miscoverage at the states the filter releases at, under whatever law they come from; it says
nothing of any single batch, and nothing of violations, which the trials count on their own. Should the
threshold dip below 0 (by at most ``eta alpha n_max``, after a run of covered states), every scored state there
counts as an error, the bound's or not (the score is clipped at 0): conservative, and what the update needs.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class AdaptiveSettings:
    """The update's step (``eta / sigma`` per release state), trials per batch, and the sequence's length."""

    step: float = 0.05
    batch: int = 50
    trials: int = 5000

    def __post_init__(self):
        if not (isinstance(self.step, (int, float)) and math.isfinite(self.step) and self.step >= 0):
            raise ValueError(f"adaptive step must be a finite number >= 0, got {self.step!r}")
        for name in ("batch", "trials"):
            value = getattr(self, name)
            if int(value) != value or value < 1:
                raise ValueError(f"adaptive {name} must be a positive integer, got {value!r}")
        if self.trials % self.batch:
            raise ValueError(f"adaptive trials ({self.trials}) must be a multiple of batch ({self.batch})")

    @property
    def batches(self) -> int:
        return self.trials // self.batch


@dataclass(frozen=True)
class Tracked:
    """A tracked sequence: per batch the threshold it ran at, its release states and its errors."""

    q: np.ndarray  # (K + 1,) q_1 .. q_{K+1}; batch k ran at q[k]
    states: np.ndarray  # (K,) N_k
    errors: np.ndarray  # (K,) E_k
    eta: float
    alpha: float
    score_max: float  # the largest score observed (B is max(q_1, this))
    score_min: float = 0.0  # the smallest (L is min(q_1, this))

    @property
    def miscoverage(self) -> float:
        """E / N over the whole sequence (NaN without a release state)."""
        n = int(self.states.sum())
        return float(self.errors.sum() / n) if n else float("nan")

    @property
    def bound(self) -> float:
        """``(B - L + eta n_max) / (eta N)`` with ``B``, ``L`` the largest and smallest of ``q_1`` and the scores:
        the guarantee's radius for this run (inf for ``eta = 0`` or no release state)."""
        q1 = float(self.q[0])
        return long_run_bound(max(q1, self.score_max), self.eta, int(self.states.max(initial=0)),
                              int(self.states.sum()), low=min(q1, self.score_min))


def long_run_bound(b: float, eta: float, n_max: int, n: int, low: float = 0.0) -> float:
    """The deterministic radius of ``|E / N - alpha|`` for scores and start in ``[low, b]``:
    ``(b - low + eta n_max) / (eta n)``."""
    if eta <= 0 or n <= 0:
        return float("inf")
    return (float(b) - float(low) + eta * n_max) / (eta * n)


def radii_at_batch_ends(q1: float, eta: float, scores, batches) -> tuple[np.ndarray, np.ndarray]:
    """A sequence's scored release states (their ``scores`` and the ``batches`` they came in, in order): the
    states scored by the end of each batch that scored any, and the long-run radius there, with the sequence's
    B and L (of ``q1`` and every score) and n_max."""
    scores = np.asarray(scores, dtype=np.float64)
    if scores.size == 0:
        return np.zeros(0, dtype=int), np.zeros(0)
    b, low = max(float(q1), float(scores.max())), min(float(q1), float(scores.min()))
    counts = np.unique(np.asarray(batches), return_counts=True)[1]
    ends = np.cumsum(counts)
    return ends, np.array([long_run_bound(b, eta, int(counts.max()), int(n), low=low) for n in ends])


def update(q: float, errors: int, states: int, eta: float, alpha: float) -> float:
    """One batch's update: ``q + eta (errors - alpha states)``."""
    return float(q) + float(eta) * (int(errors) - float(alpha) * int(states))


def track(observe: Callable[[int, float], np.ndarray], batches: int, q1: float, eta: float,
          alpha: float) -> Tracked:
    """Runs ``batches`` batches: ``observe(k, q)`` runs batch ``k`` at threshold ``q`` and returns the scores of
    its release states (known once it has ended); each batch's errors update the next batch's threshold."""
    if not 0 < alpha < 1:
        raise ValueError(f"alpha must be in (0, 1), got {alpha!r}")
    if not (math.isfinite(eta) and eta >= 0):
        raise ValueError(f"eta must be a finite number >= 0, got {eta!r}")
    if math.isnan(q1) or (eta > 0 and not math.isfinite(q1)):
        raise ValueError(f"the start threshold must be finite to be updated, got {q1!r}")
    qs, states, errors = [float(q1)], [], []
    score_max, score_min = -math.inf, math.inf
    for k in range(int(batches)):
        scores = np.asarray(observe(k, qs[-1]), dtype=np.float64)
        if not np.isfinite(scores).all():
            raise ValueError(f"batch {k}: a score is not finite; an error must be observed, not guessed")
        e = int((scores > qs[-1]).sum())
        states.append(int(scores.size))
        errors.append(e)
        if scores.size:
            score_max, score_min = max(score_max, float(scores.max())), min(score_min, float(scores.min()))
        qs.append(update(qs[-1], e, scores.size, eta, alpha))
    return Tracked(q=np.asarray(qs), states=np.asarray(states, dtype=np.int64),
                   errors=np.asarray(errors, dtype=np.int64), eta=float(eta), alpha=float(alpha),
                   score_max=score_max if math.isfinite(score_max) else float(q1),
                   score_min=score_min if math.isfinite(score_min) else float(q1))


def running_miscoverage(states: Sequence[int], errors: Sequence[int]) -> np.ndarray:
    """After each batch, the errors so far over the release states so far (NaN before the first state)."""
    n = np.cumsum(np.asarray(states, dtype=np.float64))
    e = np.cumsum(np.asarray(errors, dtype=np.float64))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, e / np.where(n > 0, n, 1), np.nan)
