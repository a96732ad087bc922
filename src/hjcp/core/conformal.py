"""Conformal math: scores, the exact split-conformal quantile, Lemma 1 and Theorem 1.

The rank ``ceil((n + 1)(1 - alpha))`` is computed in exact rational
arithmetic: a float ``alpha`` is read as the shortest decimal that prints as
it (``0.1`` is 1/10, not 0.1000000000000000055...), so ``n = 9, alpha = 0.1``
gives rank 9, where ``ceil(10 * (1 - 0.1))`` in floating point gives 10.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from decimal import Decimal
from fractions import Fraction
from numbers import Rational

import numpy as np


def _is_tensor(x) -> bool:
    # torch is only imported by callers that hold tensors; this module works without it.
    torch = sys.modules.get("torch")
    return torch is not None and isinstance(x, torch.Tensor)


def nonconformity_scores(v_theta, v_star):
    """The one-sided score ``s = max(0, V_theta(x) - V*(x))``, elementwise."""
    if _is_tensor(v_theta):
        return (v_theta - v_star).clamp(min=0)
    return np.maximum(0.0, np.asarray(v_theta, dtype=float) - np.asarray(v_star, dtype=float))


def exact_fraction(alpha) -> Fraction:
    """``alpha`` as an exact fraction: floats by their shortest decimal repr, rationals as they are."""
    if isinstance(alpha, (Fraction, Rational)):
        return Fraction(alpha)
    if isinstance(alpha, Decimal):
        return Fraction(alpha)
    value = float(alpha)
    if math.isnan(value) or math.isinf(value):
        return Fraction(0) if math.isnan(value) else Fraction(-1)
    return Fraction(repr(value))


def _checked_alpha(alpha) -> Fraction:
    if isinstance(alpha, float) and math.isnan(alpha):
        raise ValueError("alpha is NaN; it must be in (0, 1)")
    frac = exact_fraction(alpha)
    if isinstance(alpha, (float, int, np.floating, np.integer)) and not math.isfinite(float(alpha)):
        raise ValueError(f"alpha must be in (0, 1), got {alpha!r}")
    if not 0 < frac < 1:
        raise ValueError(f"alpha must be in (0, 1), got {alpha!r}")
    return frac


def conformal_rank(n: int, alpha) -> int:
    """``ceil((n + 1)(1 - alpha))``, exactly; may exceed ``n``."""
    if int(n) != n or n < 1:
        raise ValueError(f"the calibration set size must be a positive integer, got {n!r}")
    a = _checked_alpha(alpha)
    return math.ceil((int(n) + 1) * (1 - a))


def conformal_quantile(scores, alpha):
    """q_hat(alpha): the ``ceil((n + 1)(1 - alpha))``-th smallest score, ``+inf`` when that rank exceeds n.

    ``alpha`` may be one number (a float is returned) or an array of them (an
    array of the same shape is returned). Empty scores, NaN scores, or an
    alpha outside (0, 1) raise a ValueError that says which.
    """
    s = scores.detach().cpu().numpy() if _is_tensor(scores) else np.asarray(scores, dtype=float)
    s = s.astype(float).ravel()
    if s.size == 0:
        raise ValueError("scores is empty: conformal_quantile needs at least one calibration score")
    nan = np.flatnonzero(np.isnan(s))
    if nan.size:
        raise ValueError(f"scores contain {nan.size} NaN value(s), first at index {nan[0]}")
    ordered = np.sort(s)
    n = ordered.size

    def one(a) -> float:
        k = conformal_rank(n, a)
        return float("inf") if k > n else float(ordered[k - 1])

    if np.ndim(alpha) == 0:
        return one(alpha.item() if isinstance(alpha, np.ndarray) else alpha)
    alphas = np.asarray(alpha, dtype=object)
    if alphas.size == 0:
        raise ValueError("alpha is an empty array")
    return np.array([one(a) for a in alphas.ravel()], dtype=float).reshape(alphas.shape)


def coverage_distribution(n: int, alpha):
    """Lemma 1: the coverage given the calibration set, ``Beta(n + 1 - l, l)`` with ``l = floor((n + 1) alpha)``.

    Returns a frozen ``scipy.stats.beta``. When ``l = 0`` the quantile is
    ``+inf`` and the coverage is 1 for every calibration set; there is no Beta
    law, so a ValueError says so.
    """
    if int(n) != n or n < 1:
        raise ValueError(f"the calibration set size must be a positive integer, got {n!r}")
    a = _checked_alpha(alpha)
    from scipy import stats

    l = math.floor((int(n) + 1) * a)
    if l == 0:
        raise ValueError(f"floor((n + 1) alpha) = 0 for n = {n}, alpha = {alpha}: q_hat is +inf and coverage is 1")
    return stats.beta(int(n) + 1 - l, l)


def coverage_p_value(covered: int, m: int, n: int, alpha) -> float:
    """The one-sided exact test of Lemma 1 on ``m`` fresh points, ``covered`` of which the bound covered.

    The p-value ``P(X <= covered)`` under the law of the count when calibration
    set and fresh points are exchangeable: given the calibration set the count is
    ``Binomial(m, C)``, and the coverage ``C`` is ``coverage_distribution(n, alpha)``,
    so ``X ~ BetaBinomial(m, n + 1 - l, l)``. A small value says the bound covers
    less often than Lemma 1 allows. Testing against ``Binomial(m, 1 - alpha)``
    instead would ignore the calibration set's own draw and reject a correct
    procedure far more often than its level says. Ties among the scores only
    raise the coverage, so the test stays valid (conservative) with them.
    """
    check_trial_counts(m, covered, "m (fresh points)")
    if conformal_rank(n, alpha) > n:  # q_hat = +inf covers every point (and n, alpha are checked)
        return 1.0
    from scipy import stats

    a, b = coverage_distribution(n, alpha).args
    return float(stats.betabinom.cdf(int(covered), int(m), a, b))


@dataclass(frozen=True)
class Certificate:
    """Theorem 1: ``P(J > 0) ~ Beta(a, b)`` with ``a = n - k``, ``b = k + 1``.

    ``lower`` is the one-sided ``(1 - delta)`` lower bound ``beta.ppf(delta, a, b)``,
    the exact Clopper-Pearson bound for ``n - k`` safe trials out of ``n``
    (0 when every trial failed).
    """

    n: int
    k: int
    delta: float
    a: int
    b: int
    mean: float
    lower: float

    @property
    def distribution(self):
        from scipy import stats

        if self.a == 0:
            raise ValueError("k = n: every trial failed and Beta(0, n + 1) is degenerate at 0")
        return stats.beta(self.a, self.b)


def check_trial_counts(n: int, k: int, n_name: str = "n") -> None:
    """``n`` trials (a positive integer) of which ``k`` (an integer in ``[0, n]``) failed."""
    if int(n) != n or n < 1:
        raise ValueError(f"{n_name} must be a positive integer, got {n!r}")
    if int(k) != k or not 0 <= k <= n:
        raise ValueError(f"k must be an integer in [0, n] = [0, {n}], got {k!r}")


def certify(n: int, k: int, delta: float = 0.05) -> Certificate:
    """Phase 2 certificate from ``n`` trials of which ``k`` entered the failure set."""
    check_trial_counts(n, k, "n (N_cert)")
    if not 0 < delta < 1:
        raise ValueError(f"delta must be in (0, 1), got {delta!r}")
    from scipy import stats

    n, k = int(n), int(k)
    a, b = n - k, k + 1
    lower = 0.0 if a == 0 else float(stats.beta.ppf(delta, a, b))
    return Certificate(n=n, k=k, delta=float(delta), a=a, b=b, mean=a / (a + b), lower=lower)


def wilson_interval(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion (``(nan, nan)`` with no trials)."""
    from scipy import stats

    if trials == 0:
        return (float("nan"), float("nan"))
    ci = stats.binomtest(int(successes), int(trials)).proportion_ci(confidence_level=confidence, method="wilson")
    return (float(ci.low), float(ci.high))
