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

from hjcp.core.conformal import check_trial_counts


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


def risk_controlled(env, make_controller, alphas: Sequence[float], selection_x0, fresh_x0, epsilon: float,
                    delta: float) -> dict:
    """Learn then Test on the selection trials ``selection_x0``, then Phase 2 at the chosen alpha on fresh
    trials: ``risk_from_curve`` on the curve of ``make_controller`` over ``alphas`` on the selection trials.

    ``make_controller(alpha) -> (controller, q_hat)`` as in ``hjcp.evaluate.quality.controller_curve``."""
    from hjcp.evaluate.quality import controller_curve

    return risk_from_curve(env, make_controller, controller_curve(env, make_controller, alphas, selection_x0),
                           fresh_x0, epsilon, delta)


def risk_from_curve(env, make_controller, curve, fresh_x0, epsilon: float, delta: float) -> dict:
    """Learn then Test on a selection curve, then Phase 2 at the chosen alpha on fresh trials.

    ``curve`` has one row per alpha with its ``trials`` and ``violations`` on trials independent of the
    calibration and of ``fresh_x0`` (the workflow's: the evaluation cells). Returns the chosen alpha (NaN when
    even the smallest alpha is not rejected: no alpha of the grid is certified), its selection violation, and
    on the fresh stream its violation, success, timeouts and Theorem 1's ``(1 - delta)`` lower bound on the
    probability that a trial is safe.
    """
    from hjcp.core.conformal import certify
    from hjcp.evaluate.quality import controller_curve

    trials = {int(n) for n in curve.trials}
    if len(trials) != 1:
        raise ValueError(f"the selection curve mixes trial counts {sorted(trials)}; Learn then Test needs one")
    (n,) = trials
    ltt = learn_then_test(list(curve.alpha), list(curve.violations), n, epsilon, delta)
    row = {"epsilon": float(epsilon), "delta": float(delta), "selection_trials": n,
           "alpha": np.nan, "selection_violation": np.nan, "fresh_trials": int(fresh_x0.shape[0]),
           "fresh_violation": np.nan, "fresh_success": np.nan, "fresh_timeouts": np.nan,
           "certified_safe": np.nan}
    if ltt.alpha is None:
        return row
    chosen = curve[curve.alpha == ltt.alpha].iloc[0]
    fresh = controller_curve(env, make_controller, [ltt.alpha], fresh_x0).iloc[0]
    cert = certify(int(fresh.trials), int(fresh.violations), delta)
    row.update(alpha=ltt.alpha, selection_violation=int(chosen.violations) / n,
               fresh_violation=float(fresh.violation), fresh_success=float(fresh.success),
               fresh_timeouts=float(fresh.timeouts), certified_safe=float(cert.lower))
    return row


def policy_risk(env, spec, curve, alphas: Sequence[float], controller_at, *, epsilon: float, delta: float,
                n_cert: int, device="cpu") -> dict:
    """One policy's risk-controlled alpha on its evaluation curve (``curve``: its cells' summary at
    ``alphas``), and Phase 2 of ``controller_at(alpha)`` at that alpha on ``n_cert`` trials of the
    ``risk-certification`` stream; as a row of the risk table."""
    from hjcp.core.seeding import stream

    if curve.controller.nunique() != 1 or curve.controller.iloc[0] != spec.name:
        raise ValueError(f"{spec.name}: its risk control read cells of {sorted(set(curve.controller))}")
    if sorted(curve.alpha) != sorted(float(a) for a in alphas):
        raise ValueError(f"{spec.name}: the cells hold alphas {sorted(curve.alpha)}, expected {sorted(alphas)}")

    def make(alpha):
        ctrl = controller_at(alpha)
        return ctrl, ctrl.quantiles[0] if spec.kind == "member" else float("nan")

    fresh = env.sample_initial(int(n_cert), generator=stream("risk-certification", 0, device=device))
    return {"policy": spec.name, "kind": spec.kind, "mode": spec.mode,
            **risk_from_curve(env, make, curve, fresh, epsilon, delta)}
