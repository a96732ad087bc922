"""Every ensemble of two or more members against its own members, at one alpha (issue: all 26 subsets).

For each subset, each calibration mode (``hjcp.safety.modes.MODES``) and each strategy, Algorithm 2
runs on the evaluation trials that the member cells use (common random numbers). ``compare`` then sets each
ensemble against its members' mean and against its best member, chosen by Table 2's rule on the disjoint
selection stream, and marks it *no worse* when its violation's upper 95% bound is at most the best member's
and its success is at least the best member's less ``SUCCESS_SLACK``.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import combinations

import numpy as np
import pandas as pd

from hjcp.core.conformal import wilson_interval

SUCCESS_SLACK = 0.02


def all_subsets(seeds: Sequence[int], min_size: int = 2) -> list[tuple[int, ...]]:
    """Every subset of ``seeds`` with at least ``min_size`` members, smallest first: 26 for five seeds."""
    seeds = sorted(int(s) for s in seeds)
    return [c for size in range(min_size, len(seeds) + 1) for c in combinations(seeds, size)]


def subset_jobs(seeds: Sequence[int], min_size: int = 2) -> list[tuple[int, int]]:
    """The (size, last) pairs that split ``all_subsets`` into jobs: one job per size and highest seed.

    A job then waits only for the members up to its highest seed, so the subsets without the member that
    trains last run while it trains."""
    seeds = sorted(int(s) for s in seeds)
    return [(size, last) for size in range(min_size, len(seeds) + 1) for last in seeds[size - 1:]]


def subsets_of_job(seeds: Sequence[int], size: int, last: int) -> list[tuple[int, ...]]:
    """The subsets of one job: ``size`` members of ``seeds`` whose highest seed is ``last``."""
    chosen = [c for c in all_subsets(seeds) if len(c) == int(size) and c[-1] == int(last)]
    if not chosen:
        raise ValueError(f"no subset of {int(size)} members of seeds {sorted(seeds)} ends with seed {last}")
    return chosen


def _rates(prefix: str, k_violated: int, k_success: int, n: int) -> dict:
    (v_lo, v_hi), (s_lo, s_hi) = wilson_interval(k_violated, n), wilson_interval(k_success, n)
    return {f"{prefix}violation": k_violated / n, f"{prefix}violation_low": v_lo, f"{prefix}violation_high": v_hi,
            f"{prefix}success": k_success / n, f"{prefix}success_low": s_lo, f"{prefix}success_high": s_hi}


def evaluate_subsets(env, members: dict, scores: dict, subsets, alpha: float, x0, *, strategies, modes,
                     n_joint: int, joint_seed: int = 0) -> pd.DataFrame:
    """One row per (subset, mode, strategy): Algorithm 2's violation and success on the trials ``x0``."""
    import torch

    from hjcp.safety.modes import MODES, joint_calibration, residuals
    from hjcp.evaluate.names import subset_label
    from hjcp.safety.filters import EnsembleFilter
    from hjcp.core.rollout import simulate
    from hjcp.core.seeding import stream

    rows = []
    device = x0.device
    for subset in subsets:
        ensemble = [members[s] for s in subset]
        joint = None
        if any(MODES[mode].needs_joint for mode in modes):  # the registry says which modes need it
            label_key = sum(1 << int(s) for s in subset)  # one joint-calibration stream per subset
            joint = joint_calibration(residuals(env, ensemble, n_joint,
                                                initial_generator=stream("subset-joint", joint_seed, label_key,
                                                                         device=device),
                                                pick_generator=stream("subset-joint-pick", joint_seed, label_key,
                                                                      device=device)))
        for mode in modes:
            qs = MODES[mode]([scores[s] for s in subset], joint, alpha)
            for strategy in strategies:
                with torch.inference_mode():
                    out = simulate(env, EnsembleFilter(ensemble, qs, strategy, env=env), x0)
                n = len(out)
                rows.append({"subset": subset_label(subset), "size": len(subset), "mode": mode, "strategy": strategy,
                             "alpha": float(alpha), "trials": n,
                             **_rates("", int(out.violated.sum()), int(out.success.sum()), n)})
    return pd.DataFrame(rows)


def compare(ensembles: pd.DataFrame, member_cells: pd.DataFrame, selection_cells: pd.DataFrame,
            max_violation: float) -> pd.DataFrame:
    """Each ensemble row with its members' mean, its best member (Table 2's rule on the selection stream, both
    rates read from the evaluation cells) and whether it is no worse than that member."""
    from hjcp.evaluate.names import parse_subset
    from hjcp.evaluate.cells import summarize
    from hjcp.evaluate.quality import best_member

    members = {r.controller: r for r in summarize(member_cells).itertuples()}
    chosen_on = summarize(selection_cells).set_index("controller")
    out = []
    for r in ensembles.itertuples(index=False):
        names = [f"member{s}" for s in parse_subset(r.subset)]
        best = members[best_member(chosen_on.loc[names].reset_index(), max_violation)]
        row = r._asdict()
        row["mean_violation"] = float(np.mean([members[n].violation_rate for n in names]))
        row["mean_success"] = float(np.mean([members[n].success_rate for n in names]))
        row["best_member"] = best.controller
        row.update({f"best_{k}": getattr(best, f"{k}_rate") for k in ("violation", "success")})
        row.update(best_violation_low=best.violation_low, best_violation_high=best.violation_high,
                   best_success_low=best.success_low, best_success_high=best.success_high)
        row["no_worse"] = bool(r.violation_high <= best.violation_high and r.success >= best.success_rate - SUCCESS_SLACK)
        out.append(row)
    return pd.DataFrame(out)


def summary_markdown(table: pd.DataFrame) -> str:
    """Per mode and strategy: how many subsets are no worse than their best member, and the rows."""
    first = table.iloc[0]
    lines = [f"All {table.subset.nunique()} ensembles of two or more members at alpha = {first.alpha:g}, "
             f"{int(first.trials)} trials each (95% Wilson intervals). No worse: violation's upper bound <= the best "
             f"member's and success >= the best member's - {SUCCESS_SLACK:g}; the best member is chosen by Table 2's "
             "rule on the selection stream.", "",
             "| mode | strategy | no worse than the best member | lower violation than the member mean |",
             "|---|---|---|---|"]
    for (mode, strategy), g in table.groupby(["mode", "strategy"], sort=False):
        lines.append(f"| {mode} | {strategy} | {int(g.no_worse.sum())} of {len(g)} "
                     f"| {int((g.violation < g.mean_violation).sum())} of {len(g)} |")
    lines += ["", "| subset | mode | strategy | violation | success | best member | its violation | its success "
              "| no worse |", "|---|---|---|---|---|---|---|---|---|"]
    for r in table.itertuples():
        lines.append(f"| {r.subset} | {r.mode} | {r.strategy} | {r.violation:.3f} [{r.violation_low:.3f}, "
                     f"{r.violation_high:.3f}] | {r.success:.3f} | {r.best_member} | {r.best_violation:.3f} "
                     f"[{r.best_violation_low:.3f}, {r.best_violation_high:.3f}] | {r.best_success:.3f} "
                     f"| {'yes' if r.no_worse else 'no'} |")
    return "\n".join(lines) + "\n"
