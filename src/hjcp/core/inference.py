"""Hypothesis tests behind every "holds" and "no worse" the project reports.

* ``coverage_test``: the one-sided exact test of ``coverage >= 1 - alpha`` from
  ``covered`` of ``m`` independent states, and ``detectable_shortfall``, the
  smallest shortfall that test finds with a given power at that ``m``, so that
  a test that does not reject says how much it could have seen.
* ``paired_noninferiority``: two controllers run on the same trials; is the
  candidate's rate of a bad event (a violation, a failure to succeed) at most
  the reference's plus a margin? An exact unconditional test on the discordant
  pairs, with the nuisance restricted to a confidence interval (Berger and
  Boos, 1994), and the exact interval of the difference that inverts it.
* ``holm`` and ``benjamini_hochberg``: adjusted p-values over a family.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import optimize, stats

from hjcp.core.conformal import _checked_alpha, check_trial_counts, coverage_distribution, conformal_rank


def _level(value: float, name: str) -> float:
    if not 0 < value < 1:
        raise ValueError(f"{name} must be in (0, 1), got {value!r}")
    return float(value)


def holm(p_values: Sequence[float]) -> np.ndarray:
    """Holm's step-down adjusted p-values: reject hypothesis i at family-wise level a when ``adjusted[i] <= a``.

    Valid under any dependence between the tests (Holm, 1979)."""
    p = np.asarray(p_values, dtype=float)
    if p.ndim != 1 or np.isnan(p).any() or ((p < 0) | (p > 1)).any():
        raise ValueError("p-values must be a flat sequence of numbers in [0, 1]")
    m = p.size
    order = np.argsort(p, kind="stable")
    stepped = np.maximum.accumulate((m - np.arange(m)) * p[order])
    adjusted = np.empty(m)
    adjusted[order] = np.minimum(stepped, 1.0)
    return adjusted


def benjamini_hochberg(p_values: Sequence[float]) -> np.ndarray:
    """Benjamini-Hochberg adjusted p-values (false discovery rate; valid for independent or positively
    dependent tests): ``scipy.stats.false_discovery_control``."""
    p = np.asarray(p_values, dtype=float)
    if p.ndim != 1 or np.isnan(p).any() or ((p < 0) | (p > 1)).any():
        raise ValueError("p-values must be a flat sequence of numbers in [0, 1]")
    return stats.false_discovery_control(p, method="bh") if p.size else p


def _count_law(m: int, alpha, n_cal: int | None):
    """The law of the covered count on ``m`` states at exactly the promised coverage: ``Binomial(m, 1 - alpha)``
    for a fixed bound, or Lemma 1's ``BetaBinomial`` when the bound is a conformal quantile of ``n_cal``
    exchangeable scores (its coverage is itself random, ``coverage_distribution(n_cal, alpha)``)."""
    if n_cal is None:
        return stats.binom(int(m), 1 - float(_checked_alpha(alpha)))
    a, b = coverage_distribution(n_cal, alpha).args
    return stats.betabinom(int(m), a, b)


def coverage_test(covered: int, m: int, alpha, n_cal: int | None = None) -> float:
    """The one-sided exact p-value of ``coverage >= 1 - alpha`` after ``covered`` of ``m`` states were covered:
    ``P(X <= covered)`` under ``_count_law``. A small value says the bound covers less often than promised.

    With ``n_cal`` the null is Lemma 1 itself (calibration and test states exchangeable), which a correct
    procedure meets exactly; without it, the null is a fixed coverage of ``1 - alpha``."""
    check_trial_counts(m, covered, "m (states)")
    if n_cal is not None and conformal_rank(n_cal, alpha) > n_cal:
        return 1.0  # q_hat = +inf covers everything
    return float(_count_law(m, alpha, n_cal).cdf(int(covered)))


def detectable_shortfall(m: int, alpha, level: float = 0.05, power: float = 0.8,
                         n_cal: int | None = None) -> float:
    """The smallest shortfall ``d`` such that ``coverage_test`` at ``level`` rejects with probability ``power``
    when the coverage is ``1 - alpha - d``: the count is then ``Binomial(m, 1 - alpha - d)`` (given the
    calibration set). NaN when even zero coverage is not detected (``m`` too small)."""
    check_trial_counts(m, 0, "m (states)")
    level, power = _level(level, "level"), _level(power, "power")
    target = 1 - float(_checked_alpha(alpha))
    law = _count_law(m, alpha, n_cal)
    if n_cal is not None and conformal_rank(n_cal, alpha) > n_cal:
        return float("nan")
    critical = int(law.ppf(level))  # reject when X <= c, the largest c with P(X <= c) <= level
    while critical >= 0 and law.cdf(critical) > level:
        critical -= 1
    if critical < 0:
        return float("nan")

    def rejection(coverage: float) -> float:
        return float(stats.binom.cdf(critical, int(m), coverage)) - power

    if rejection(0.0) < 0:
        return float("nan")
    if rejection(target) >= 0:
        return 0.0
    return target - float(optimize.brentq(rejection, 0.0, target, xtol=1e-10))


@dataclass(frozen=True)
class PairedTest:
    """Candidate against reference on ``n`` shared trials, for one bad event (a violation, say).

    ``worse`` trials were bad for the candidate only and ``better`` for the reference only; ``difference`` is
    ``(worse - better) / n``, the candidate's rate less the reference's; ``low``, ``high`` its exact two-sided
    ``confidence`` interval; ``p_value`` that of "the candidate is worse by ``margin`` or more"."""

    n: int
    worse: int
    better: int
    margin: float
    difference: float
    low: float
    high: float
    p_value: float


# The share of the test's level spent on the nuisance's confidence interval (Berger and Boos, 1994).
NUISANCE_GAMMA = 1e-3
_GRID = 61
_TAIL = 1e-12


@functools.lru_cache(maxsize=4)
def _nuisance_grid(n: int, delta: float, lo: float, hi: float):
    """What ``_tail_sup`` needs of the grid over ``[lo, hi]`` whatever ``t`` is: the counts ``k`` of ``N10``, each
    grid value's ``p01 / (1 - p10)`` and ``P(N10 = k)`` (read-only); None for an empty range. Cached because a
    power calculation asks for several ``t`` at one discordant count, hence at one interval, one after another
    (an entry holds up to 63 x (n + 1) floats: a few entries are enough)."""
    lo, hi = max(lo, abs(delta)), min(hi, 1.0)
    if lo > hi:
        return None
    pd = np.unique(np.concatenate([np.linspace(lo, hi, _GRID), [lo, hi]]))[:, None]
    p10 = np.clip((pd + delta) / 2, 0.0, 1.0)
    p01 = np.clip((pd - delta) / 2, 0.0, 1.0)
    # N10 beyond the largest grid value's (1 - _TAIL) quantile adds at most _TAIL: cut there and count it
    k = np.arange(int(stats.binom.isf(_TAIL, n, float(p10.max()))) + 1)[None, :]
    share = np.where(p10 < 1, np.clip(p01 / np.maximum(1 - p10, 1e-300), 0.0, 1.0), 0.0)
    pmf = stats.binom.pmf(k, n, p10)
    for array in (k, share, pmf):
        array.setflags(write=False)
    return k, share, pmf


def _tail_sup(n: int, t: int, delta: float, lo: float, hi: float) -> float:
    """``sup P(T <= t)`` over discordance ``p_d`` in ``[lo, hi]`` (a grid of ``_GRID`` values and both ends),
    where ``T = N10 - N01`` for a trinomial with ``p10 - p01 = delta`` and ``p10 + p01 = p_d``."""
    grid = _nuisance_grid(int(n), float(delta), float(lo), float(hi))
    if grid is None:
        return 0.0
    k, share, pmf = grid
    # P(N01 >= k - t | N10 = k), N01 | N10 = k ~ Binomial(n - k, p01 / (1 - p10))
    given = stats.binom.sf(k - t - 1, n - k, share)
    tail = (pmf * given).sum(axis=1)
    return min(float(tail.max()) + _TAIL, 1.0)


@functools.lru_cache(maxsize=4096)
def _discordance_interval(discordant: int, n: int, gamma: float) -> tuple[float, float]:
    """The ``1 - gamma`` Clopper-Pearson interval of the discordance; a test's bisection asks for it ~30 times."""
    ci = stats.binomtest(discordant, n).proportion_ci(confidence_level=1 - gamma, method="exact")
    return float(ci.low), float(ci.high)


def _p_value(n: int, worse: int, better: int, delta: float, gamma: float) -> float:
    """The exact unconditional p-value of ``p10 - p01 >= delta`` (small ``T = worse - better`` rejects)."""
    low, high = _discordance_interval(worse + better, n, gamma)
    return min(1.0, _tail_sup(n, worse - better, delta, low, high) + gamma)


def paired_noninferiority(candidate_bad, reference_bad, margin: float, confidence: float = 0.95) -> PairedTest:
    """Is the candidate's rate of a bad event at most the reference's plus ``margin``, on shared trials?

    ``candidate_bad`` and ``reference_bad`` are per-trial booleans, trial by trial the same initial state. The
    statistic is ``N10 - N01`` (bad for the candidate only, less bad for the reference only); its exact
    p-value maximises over the discordance ``p10 + p01`` within its ``1 - NUISANCE_GAMMA`` Clopper-Pearson
    interval and adds ``NUISANCE_GAMMA``, so the test's level holds exactly at every nuisance value. The
    interval of the difference inverts the same test at ``(1 - confidence) / 2`` on each side.
    """
    a = np.asarray(candidate_bad, dtype=bool)
    b = np.asarray(reference_bad, dtype=bool)
    if a.shape != b.shape or a.ndim != 1 or a.size == 0:
        raise ValueError(f"need two equal, non-empty per-trial vectors, got shapes {a.shape} and {b.shape}")
    if not -1 < margin < 1:
        raise ValueError(f"margin must be in (-1, 1), got {margin!r}")
    confidence = _level(confidence, "confidence")
    n, worse, better = int(a.size), int((a & ~b).sum()), int((~a & b).sum())
    gamma = NUISANCE_GAMMA
    side = (1 - confidence) / 2

    def upper(delta):  # p-value of "difference >= delta": small when the difference is clearly below delta
        return _p_value(n, worse, better, delta, gamma)

    def lower(delta):  # p-value of "difference <= delta", by symmetry (swap the two controllers)
        return _p_value(n, better, worse, -delta, gamma)

    estimate = (worse - better) / n

    def crossing(pvalue, rejected: float, kept: float) -> float:
        """Bisect between a delta the test rejects and one it keeps; the kept end, so the interval errs wide."""
        if pvalue(rejected) > side:
            return rejected  # even the extreme is kept: the interval reaches it
        while abs(kept - rejected) > 1e-4:
            mid = (rejected + kept) / 2
            if pvalue(mid) <= side:
                rejected = mid
            else:
                kept = mid
        return kept

    # upper(delta) falls as delta grows and lower(delta) rises: each has one crossing on its side of the estimate
    high = crossing(upper, 1.0, estimate)
    low = crossing(lower, -1.0, estimate)
    return PairedTest(n=n, worse=worse, better=better, margin=float(margin), difference=estimate,
                      low=float(low), high=float(high),
                      p_value=float(upper(float(margin))))


@functools.lru_cache(maxsize=65536)
def paired_p_value(n: int, worse: int, better: int, margin: float) -> float:
    """``paired_noninferiority``'s p-value of "the candidate is worse by ``margin`` or more" from the counts alone
    (``worse`` trials bad for the candidate only, ``better`` for the reference only, of ``n``)."""
    return _p_value(int(n), int(worse), int(better), float(margin), NUISANCE_GAMMA)


def paired_rejection(n: int, p10: float, p01: float, margin: float, level: float, p_value=paired_p_value,
                     tail: float = 1e-12) -> float:
    """The exact probability that a paired test rejects "worse by ``margin`` or more" at ``level`` when a trial
    is bad for the candidate only with probability ``p10`` and for the reference only with ``p01``.

    Exact by enumeration: the discordant count ``D = N10 + N01`` is ``Binomial(n, p10 + p01)`` and, given
    ``D``, ``N10`` is ``Binomial(D, p10 / (p10 + p01))``; at each ``D`` the test rejects the smallest ``N10``
    (``p_value(n, N10, D - N10, margin)`` grows with ``N10``), up to a critical count, walked from the previous
    ``D``'s.
    Counts of ``D`` less likely than ``tail`` are left out (at most ``2 tail`` in all). At
    ``p10 - p01 = margin`` this is the test's level; below it, its power."""
    n = int(n)
    if not (0 <= p10 and 0 <= p01 and p10 + p01 <= 1):
        raise ValueError(f"p10 and p01 must be probabilities with p10 + p01 <= 1, got {p10!r} and {p01!r}")
    discordance = p10 + p01
    share = p10 / discordance if discordance > 0 else 0.0
    low, high = (int(stats.binom.ppf(tail, n, discordance)), int(stats.binom.isf(tail, n, discordance)) + 1)
    total, critical = 0.0, None
    for d in range(max(low, 0), min(high, n) + 1):
        p_d = float(stats.binom.pmf(d, n, discordance))
        if p_d < tail:
            continue
        if p_value(n, 0, d, margin) > level:
            continue  # not even the most favourable split of d is rejected
        # The largest N10 that is rejected (p_value grows with N10): a walk from the previous d's, which it
        # differs from by a step or two, where a bisection would ask the p-value ~log2(d) times.
        c = 0 if critical is None else min(max(critical, 0), d)
        while c > 0 and p_value(n, c, d - c, margin) > level:
            c -= 1
        while c < d and p_value(n, c + 1, d - c - 1, margin) <= level:
            c += 1
        critical = c
        total += p_d * float(stats.binom.cdf(c, d, share))
    return min(total, 1.0)


def paired_power(p_discordant: float, margin: float, level: float, power: float = 0.8,
                 difference: float = 0.0, grid: Sequence[int] | None = None) -> tuple[int | None, float]:
    """The fewest paired trials (of ``grid``, increasing) at which the exact paired test of "worse by ``margin``
    or more" rejects at ``level`` with probability ``power`` when the true difference is ``difference`` and a
    trial is discordant with probability ``p_discordant``: ``(n, its power)``, or ``(None, the power at the
    largest n)`` when none reaches it."""
    p10, p01 = (p_discordant + difference) / 2, (p_discordant - difference) / 2
    if not 0 <= p01 <= p10 + p01 <= 1 or p10 < 0:
        raise ValueError(f"a difference of {difference!r} needs a discordance of at least its size, got "
                         f"{p_discordant!r}")
    grid = list(grid or [250 * 2 ** k for k in range(10)])  # 250 to 128,000
    achieved = 0.0
    for n in grid:
        achieved = paired_rejection(n, p10, p01, margin, level)
        if achieved >= power:
            return int(n), achieved
    return None, achieved


def agreement_p(n: int, margin: float) -> float:
    """The p-value of "worse by ``margin`` or more" for a candidate that agrees with its reference on every one
    of ``n`` trials: the best a comparison of two controllers that behave alike can reach (an ensemble that is
    no better than its best member, say), and so what a family's threshold must be compared with."""
    return paired_p_value(n, 0, 0, margin)


def noninferiority_p_value(tests: Sequence[PairedTest]) -> float:
    """The intersection-union p-value of "non-inferior on every event": the largest of the tests' (Berger,
    1982); the candidate is non-inferior at level a when it is at most a."""
    if not tests:
        raise ValueError("no tests to combine")
    return max(t.p_value for t in tests)


def shortfall_label(value: float) -> str:
    return "-" if math.isnan(value) else f"{value:.3f}"
