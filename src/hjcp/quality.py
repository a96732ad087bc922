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
import torch

from hjcp.conformal import conformal_quantile, wilson_interval
from hjcp.filters import SwitchingFilter
from hjcp.rollout import simulate

# The workflow's alphas plus the small ones that n_cal = 10,000 supports (rank <= n for alpha >= 1/(n+1)).
CURVE_ALPHAS = (0.001, 0.002, 0.005, 0.01, 0.02, 0.04, 0.06, 0.08, 0.1, 0.15, 0.2)
MAX_VIOLATION = 0.05


def alpha_curve(env, member, scores, alphas: Sequence[float], x0: torch.Tensor) -> pd.DataFrame:
    """Algorithm 1 at each alpha's q_hat on the trials ``x0``: one row per alpha."""
    rows = []
    for alpha in alphas:
        q = conformal_quantile(scores, alpha)
        out = simulate(env, SwitchingFilter(member, q, env=env), x0)
        n = len(out)
        v, s, t = (int(m.sum()) for m in (out.violated, out.success, out.timed_out))
        rows.append({"alpha": float(alpha), "q_hat": q, "trials": n, "violation": v / n, "success": s / n,
                     "timeouts": t / n, "safe_fraction": float(out.safe_fraction.double().mean())})
    return pd.DataFrame(rows)


def choose_alpha(curve: pd.DataFrame, max_violation: float = MAX_VIOLATION) -> float | None:
    """The alpha of highest success among those with violation <= ``max_violation`` (ties: the smaller alpha)."""
    eligible = curve[curve.violation <= max_violation]
    if eligible.empty:
        return None
    best = eligible.sort_values(["success", "alpha"], ascending=[False, True]).iloc[0]
    return float(best.alpha)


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


def judge(env, member, scores, selection_x0: torch.Tensor, report_x0: torch.Tensor,
          alphas: Sequence[float] = CURVE_ALPHAS, max_violation: float = MAX_VIOLATION) -> CurveJudgement:
    """Choose alpha on ``selection_x0``'s curve, then report it on ``report_x0`` (disjoint trials)."""
    selection = alpha_curve(env, member, scores, alphas, selection_x0)
    alpha = choose_alpha(selection, max_violation)
    report = None if alpha is None else alpha_curve(env, member, scores, [alpha], report_x0).iloc[0]
    return CurveJudgement(selection, alpha, report)
