"""Risk-controlled alpha: a trial-level guarantee chosen before deployment (Learn then Test).

The per-step alpha of Phase 1 is not the trial-level risk: a trial makes many
switching decisions. Given a target trial violation rate ``epsilon`` and a
confidence ``delta``, each alpha of the grid is a hypothesis
``H_alpha: R(alpha) > epsilon``, where ``R`` is the filter's violation
probability per trial. On ``n`` selection trials with ``k`` violations, the
exact binomial (Clopper-Pearson) p-value of ``H_alpha`` is
``P(Binomial(n, epsilon) <= k)``. Fixed-sequence testing runs from the most
conservative alpha (the smallest) upwards at level ``delta`` each and stops at
the first hypothesis it cannot reject; the chosen alpha is the last one
rejected. The family-wise error, the chance of choosing an alpha whose risk
exceeds ``epsilon``, is at most ``delta`` whatever the dependence between the
alphas' estimates (they share trials here). Angelopoulos et al., "Learn then
Test" (2021).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

from hjcp.conformal import check_trial_counts


def binomial_p_value(k: int, n: int, epsilon: float) -> float:
    """The exact p-value of ``R > epsilon`` after ``k`` violations in ``n`` trials: ``P(Bin(n, epsilon) <= k)``."""
    check_trial_counts(n, k)
    if not 0 < epsilon < 1:
        raise ValueError(f"epsilon must be in (0, 1), got {epsilon!r}")
    return float(stats.binom.cdf(int(k), int(n), epsilon))


@dataclass(frozen=True)
class RiskControl:
    """The outcome of fixed-sequence testing over an alpha grid (ascending)."""

    alphas: tuple[float, ...]
    violations: tuple[int, ...]
    n: int
    epsilon: float
    delta: float
    p_values: tuple[float, ...]
    alpha: float | None  # the largest alpha before the first unrejected one; None if the first fails


def learn_then_test(alphas: Sequence[float], violations: Sequence[int], n: int, epsilon: float,
                    delta: float) -> RiskControl:
    """Choose alpha by fixed-sequence testing from the smallest alpha upwards (see the module docstring)."""
    if len(alphas) != len(violations) or not len(alphas):
        raise ValueError("alphas and violations must be non-empty and of equal length")
    if not 0 < delta < 1:
        raise ValueError(f"delta must be in (0, 1), got {delta!r}")
    order = np.argsort(np.asarray(alphas, dtype=float), kind="stable")
    a = tuple(float(alphas[i]) for i in order)
    k = tuple(int(violations[i]) for i in order)
    p = tuple(binomial_p_value(ki, n, epsilon) for ki in k)
    chosen = None
    for alpha, p_value in zip(a, p):
        if p_value > delta:
            break
        chosen = alpha
    return RiskControl(a, k, int(n), float(epsilon), float(delta), p, chosen)
