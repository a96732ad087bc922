"""Judging a member on its whole alpha curve, not at one alpha.

A member's quality is the highest success rate among the alphas whose
violation rate is at most a bound (0.05 by default). The alpha is chosen on a
selection stream of trials and its rates are then reported on a disjoint
stream, so the reported figure is not the maximum of noisy estimates.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from hjcp.core.conformal import conformal_quantile, wilson_interval

# Rollouts need torch; the selection rules below do not (the table jobs use them).

# The workflow's alphas plus the small ones that n_cal = 10,000 supports (rank <= n for alpha >= 1/(n+1)).
CURVE_ALPHAS = (0.001, 0.002, 0.005, 0.01, 0.02, 0.04, 0.06, 0.08, 0.1, 0.15, 0.2)
MAX_VIOLATION = 0.05


def controller_curve(env, make_controller, alphas: Sequence[float], x0) -> pd.DataFrame:
    """One row per alpha: the rates of ``make_controller(alpha)`` on the trials ``x0``.

    ``make_controller(alpha)`` returns ``(controller, q_hat)``; ``q_hat`` is
    recorded (NaN for an ensemble, which has one per member). Violations are
    also given as a count, for exact tests.
    """
    from hjcp.core.rollout import simulate

    rows = []
    for alpha in alphas:
        controller, q = make_controller(alpha)
        out = simulate(env, controller, x0)
        n = len(out)
        v, s, t = (int(m.sum()) for m in (out.violated, out.success, out.timed_out))
        rows.append({"alpha": float(alpha), "q_hat": q, "trials": n, "violations": v, "violation": v / n,
                     "success": s / n, "timeouts": t / n, "safe_fraction": float(out.safe_fraction.double().mean())})
    return pd.DataFrame(rows)


def alpha_curve(env, member, scores, alphas: Sequence[float], x0) -> pd.DataFrame:
    """Algorithm 1 at each alpha's q_hat on the trials ``x0``: one row per alpha."""
    from hjcp.safety.filters import SwitchingFilter

    def make(alpha):
        q = conformal_quantile(scores, alpha)
        return SwitchingFilter(member, q, env=env), q

    return controller_curve(env, make, alphas, x0)


def choose_alpha(curve: pd.DataFrame, max_violation: float = MAX_VIOLATION) -> float | None:
    """The alpha of highest success among those with violation <= ``max_violation`` (ties: the smaller alpha)."""
    eligible = curve[curve.violation <= max_violation]
    if eligible.empty:
        return None
    best = eligible.sort_values(["success", "alpha"], ascending=[False, True]).iloc[0]
    return float(best.alpha)


def best_member(summary: pd.DataFrame, max_violation: float = MAX_VIOLATION) -> str:
    """The one rule by which Table 2 names a group's best member, applied to its members' summary rows.

    Highest success among the members whose violation is at most
    ``max_violation`` (ties: lower violation, then the first listed); if none
    is within it, the lowest violation (ties: higher success). Apply it to
    trials disjoint from the ones reported.
    """
    if summary.empty:
        raise ValueError("best_member needs at least one member's summary row")
    rows = summary.reset_index(drop=True).assign(order=lambda f: range(len(f)))
    eligible = rows[rows.violation_rate <= max_violation]
    if len(eligible):
        ranked = eligible.sort_values(["success_rate", "violation_rate", "order"], ascending=[False, True, True])
    else:
        ranked = rows.sort_values(["violation_rate", "success_rate", "order"], ascending=[True, False, True])
    return str(ranked.iloc[0].controller)


@dataclass(frozen=True)
class CurveJudgement:
    """The selection curve, the alpha chosen on it, and that alpha's rates on the report stream."""

    selection: pd.DataFrame
    alpha: float | None
    report: pd.Series | None

    def row(self) -> dict:
        """One flat record; without an eligible alpha the rates are NaN."""
        if self.report is None:
            return {"alpha": np.nan, "q_hat": np.nan, "violation": np.nan, "success": np.nan, "timeouts": np.nan,
                    "violation_high": np.nan, "success_low": np.nan}
        r = self.report
        n = int(r.trials)
        return {"alpha": self.alpha, "q_hat": float(r.q_hat), "violation": float(r.violation),
                "success": float(r.success), "timeouts": float(r.timeouts),
                "violation_high": wilson_interval(round(r.violation * n), n)[1],
                "success_low": wilson_interval(round(r.success * n), n)[0]}


def judge(env, member, scores, selection_x0, report_x0,
          alphas: Sequence[float] = CURVE_ALPHAS, max_violation: float = MAX_VIOLATION) -> CurveJudgement:
    """Choose alpha on ``selection_x0``'s curve, then report it on ``report_x0`` (disjoint trials)."""
    selection = alpha_curve(env, member, scores, alphas, selection_x0)
    alpha = choose_alpha(selection, max_violation)
    report = None if alpha is None else alpha_curve(env, member, scores, [alpha], report_x0).iloc[0]
    return CurveJudgement(selection, alpha, report)


class CurveValidation:
    """A validate step for ``ddpg.train`` (or another learner's loop): the member's quality on its alpha curve.

    ``n_cal`` held-out calibration trajectories give the scores, Algorithm 1
    runs at every alpha's q_hat on ``trials`` held-out trials, and the quality is
    the highest success among the alphas whose violation is at most
    ``max_violation`` (0 when none is). The streams are the validation streams of
    member ``seed``, disjoint from the calibration, evaluation and quality streams.
    """

    columns = ("val_quality", "val_alpha", "val_violation")
    quality_column = "val_quality"

    def __init__(self, env, seed: int, *, n_cal: int = 1000, trials: int = 500,
                 alphas: Sequence[float] = CURVE_ALPHAS, max_violation: float = MAX_VIOLATION, device="cpu"):
        from hjcp.core.seeding import stream

        self.env, self.seed, self.n_cal = env, int(seed), int(n_cal)
        self.alphas, self.max_violation = tuple(alphas), float(max_violation)
        self.x0 = env.sample_initial(int(trials), generator=stream("validation", self.seed, device=device))

    def __call__(self, member) -> dict[str, float]:
        from hjcp.safety.calibration import calibrate_seeded

        scores = calibrate_seeded(self.env, member, self.n_cal, self.seed,
                                  streams=("validation-calibration", "validation-pick")).score.to_numpy()
        curve = alpha_curve(self.env, member, scores, self.alphas, self.x0)
        alpha = choose_alpha(curve, self.max_violation)
        if alpha is None:
            return {"val_quality": 0.0, "val_alpha": float("nan"), "val_violation": float(curve.violation.min())}
        chosen = curve[curve.alpha == alpha].iloc[0]
        return {"val_quality": float(chosen.success), "val_alpha": alpha, "val_violation": float(chosen.violation)}


def actor_gap(member, x, *, controls: int = 1024, generator=None, chunk: int = 64):
    """How far pi_safe is from maximising its own critic at each state of ``x``:
    ``max_u Q(x, u) - Q(x, pi_safe(x))`` over ``controls`` uniform random controls (and pi_safe's own), >= 0.

    A pure safety maximiser has gaps near 0; a tie-breaking objective (``progress_weight``) should not
    widen them where the filter decides, near V = 0.
    """
    import torch

    with torch.no_grad():
        u_pi = member.actor(x)
        q_pi = member.critic(x, u_pi)
        best = q_pi.clone()
        n, d = x.shape[0], u_pi.shape[1]
        for start in range(0, controls, chunk):
            k = min(chunk, controls - start)
            u = torch.rand(n, k, d, generator=generator, dtype=x.dtype, device=x.device) * 2 - 1
            q = member.critic(x[:, None].expand(-1, k, -1).reshape(n * k, -1), u.reshape(n * k, d)).reshape(n, k)
            best = torch.maximum(best, q.max(1).values)
    return best - q_pi, q_pi
