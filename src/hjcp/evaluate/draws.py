"""Conclusions across draws of members: random ensembles from a pool, each against its own best member.

One draw of five members cannot say how often an ensemble beats its best member: the answer moves with the
draw. The pool's members are trained alike (one seed each); a draw is ``size`` of them, chosen at random
without replacement from all the combinations. Each draw runs in every mode and strategy on the evaluation
trials (``hjcp.evaluate.subsets.evaluate_subsets``), and ``hjcp.evaluate.subsets.compare`` sets it against
its best member (chosen on the selection stream) with the paired tests. ``across_draws`` then summarises each
configuration over the draws: the mean difference with a bootstrap interval over draws, the share of draws
within the margins by point estimate, and the share whose paired test shows non-inferiority at 0.05. The
draws share members, so they are not independent; the bootstrap over draws treats them as exchangeable,
which is what the question asks (a new draw from the same pool), and its intervals are approximate.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from itertools import combinations

import numpy as np
import pandas as pd

from hjcp.core.seeding import numpy_stream

DRAW_LEVEL = 0.05  # per draw: the level of its own paired test


def choose_draws(pool: Sequence[int], size: int, count: int, seed: int) -> list[tuple[int, ...]]:
    """``count`` distinct ``size``-member subsets of ``pool``, drawn uniformly without replacement from all
    ``C(len(pool), size)`` (every one when ``count`` reaches that), in the order drawn."""
    pool = sorted(int(s) for s in pool)
    if len(set(pool)) != len(pool):
        raise ValueError(f"the pool repeats a seed: {pool}")
    if not 2 <= int(size) <= len(pool):
        raise ValueError(f"a draw of {size} members needs 2 <= size <= {len(pool)} (the pool's size)")
    if int(count) < 1:
        raise ValueError(f"draws.count must be positive, got {count}")
    every = list(combinations(pool, int(size)))
    if int(count) >= len(every):
        return every
    rng = numpy_stream("draws", int(seed))
    return [every[i] for i in rng.choice(len(every), size=int(count), replace=False)]


def draw_jobs(draws: Sequence[tuple[int, ...]], per_job: int) -> list[list[tuple[int, ...]]]:
    """The draws split into jobs of ``per_job`` (the last may hold fewer), in order."""
    per_job = max(1, int(per_job))
    return [list(draws[i:i + per_job]) for i in range(0, len(draws), per_job)]


def _bootstrap_mean(values: np.ndarray, rng: np.random.Generator, confidence: float = 0.95) -> tuple[float, float]:
    from scipy import stats

    values = np.asarray(values, dtype=float)
    if values.size < 2 or np.all(values == values[0]):
        return float(values.mean()), float(values.mean())
    ci = stats.bootstrap((values,), np.mean, confidence_level=confidence, n_resamples=4000, method="percentile",
                         random_state=rng).confidence_interval
    return float(ci.low), float(ci.high)


def across_draws(table: pd.DataFrame, margins: dict, seed: int = 0) -> pd.DataFrame:
    """Per mode and strategy over the draws of ``table`` (``compare``'s rows, one per draw and configuration):
    mean differences from the best member with 95% bootstrap intervals over draws; the share of draws whose
    point differences are within the margins, with a Wilson interval; the share whose paired test rejects
    "worse by a margin" at ``DRAW_LEVEL``; and what costs the ensemble where it falls outside."""
    from hjcp.core.conformal import wilson_interval

    rows = []
    for k, ((mode, strategy), g) in enumerate(table.groupby(["mode", "strategy"], sort=False)):
        n = len(g)
        within = (g.violation_difference <= margins["violation"]) & (g.success_difference >= -margins["success"])
        tested = g.noninferiority_p <= DRAW_LEVEL
        row = {"mode": mode, "strategy": strategy, "draws": n}
        for event in ("violation", "success"):
            d = g[f"{event}_difference"].to_numpy(float)
            low, high = _bootstrap_mean(d, numpy_stream("draws-bootstrap", int(seed), k, int(event == "success")))
            row.update({f"{event}_difference": float(d.mean()), f"{event}_difference_low": low,
                        f"{event}_difference_high": high, f"{event}_difference_median": float(np.median(d)),
                        f"{event}_difference_worst": float(d.max() if event == "violation" else d.min())})
        w_lo, w_hi = wilson_interval(int(within.sum()), n)
        t_lo, t_hi = wilson_interval(int(tested.sum()), n)
        row.update(within_margins=int(within.sum()), within_share=float(within.mean()), within_low=w_lo,
                   within_high=w_hi, shown_non_inferior=int(tested.sum()), shown_share=float(tested.mean()),
                   shown_low=t_lo, shown_high=t_hi,
                   violation_outside=int((g.violation_difference > margins["violation"]).sum()),
                   success_outside=int((g.success_difference < -margins["success"]).sum()))
        rows.append(row)
    return pd.DataFrame(rows)


def draws_markdown(summary: pd.DataFrame, table: pd.DataFrame, margins: dict, pool: Sequence[int]) -> str:
    first = table.iloc[0]
    n_draws = table.subset.nunique()
    size = int(first["size"])
    total = math.comb(len(pool), size)
    lines = [f"{n_draws} random draws of {size} members from a pool of {len(pool)} (seeds "
             f"{', '.join(map(str, sorted(pool)))}; {total} possible draws), each in every mode and strategy at "
             f"alpha = {first.alpha:g} on the same {int(first.trials)} evaluation trials, against its own best "
             "member (Table 2's rule on the selection stream). Differences: ensemble minus best member, mean over "
             "draws with a 95% bootstrap interval over draws (approximate: draws share members). Within margins: "
             f"the draw's violation is at most {margins['violation']:g} above its best member's and its success "
             f"at most {margins['success']:g} below, by point estimate (Wilson interval over draws). Shown: the "
             f"draw's own exact paired tests reject worse-by-a-margin at {DRAW_LEVEL:g} (no correction over draws).",
             "", "| mode | strategy | violation difference | worst | success difference | worst | within margins "
             "| shown non-inferior | violation / success outside |", "|---|---|---|---|---|---|---|---|---|"]
    for r in summary.itertuples():
        lines.append(
            f"| {r.mode} | {r.strategy} | {r.violation_difference:+.4f} [{r.violation_difference_low:+.4f}, "
            f"{r.violation_difference_high:+.4f}] | {r.violation_difference_worst:+.3f} "
            f"| {r.success_difference:+.4f} [{r.success_difference_low:+.4f}, {r.success_difference_high:+.4f}] "
            f"| {r.success_difference_worst:+.3f} | {r.within_margins} of {r.draws} ({r.within_share:.2f} "
            f"[{r.within_low:.2f}, {r.within_high:.2f}]) | {r.shown_non_inferior} of {r.draws} "
            f"| {r.violation_outside} / {r.success_outside} |")
    return "\n".join(lines) + "\n"
