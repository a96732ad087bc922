"""Conclusions across draws of members: random ensembles from a pool, each against its own best member.

One draw of five members cannot say how often an ensemble beats its best member: the answer moves with the
draw. The pool's members are trained alike (one seed each); a draw is ``size`` of them, chosen at random
without replacement from all the combinations. Each draw runs in every mode and strategy on the evaluation
trials (``hjcp.evaluate.subsets.evaluate_subsets``), and ``hjcp.evaluate.subsets.compare`` sets it against
its best member (chosen on the selection stream) with the paired tests. ``across_draws`` then summarises each
configuration over the draws: the mean difference with a two-way bootstrap interval, the share of draws within
the margins by point estimate, and the share whose paired test shows non-inferiority at 0.05.

Every draw runs on the same trials, so a draw's difference from its best member carries two sources of
variation: which members were drawn, and which initial states were drawn. A bootstrap over draws alone holds
the trials fixed and so answers for these trials only. ``two_way_bootstrap`` resamples draws and trials
independently, each with replacement, and weights every (draw, trial) difference by the product of the two
counts: the pigeonhole bootstrap of Owen (2007, Ann. Appl. Stat. 1(2)) for a crossed design: close to its
nominal coverage on a crossed design with a known answer (0.92 at 95%, tested), though a percentile
interval under-covers with few draws. Its interval covers a new draw from this pool on new trials; it does
not cover a new pool (members retrained on other seeds), and the draws share members, so it is approximate.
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


BOOTSTRAP_RESAMPLES = 4000


def two_way_bootstrap(differences: np.ndarray, rng: np.random.Generator, confidence: float = 0.95,
                      resamples: int = BOOTSTRAP_RESAMPLES) -> tuple[float, float]:
    """The percentile interval of the grand mean of ``differences`` (draws by trials) under the pigeonhole
    bootstrap: each resample draws rows and columns with replacement, independently, and weights cell
    ``(i, t)`` by how often row ``i`` times how often column ``t`` was drawn."""
    d = np.asarray(differences, dtype=float)
    if d.ndim != 2 or 0 in d.shape:
        raise ValueError(f"differences must be a non-empty draws-by-trials matrix, got shape {d.shape}")
    rows, columns = d.shape
    if np.all(d == d.flat[0]):
        return float(d.flat[0]), float(d.flat[0])
    low, high = (1 - confidence) / 2, (1 + confidence) / 2
    stats = np.empty(int(resamples))
    for start in range(0, int(resamples), 500):  # blocks, so that memory stays near 500 x trials floats
        b = min(500, int(resamples) - start)
        row_counts = rng.multinomial(rows, np.full(rows, 1 / rows), size=b).astype(float)
        column_counts = rng.multinomial(columns, np.full(columns, 1 / columns), size=b).astype(float)
        stats[start:start + b] = np.einsum("bt,bt->b", row_counts @ d, column_counts) / (rows * columns)
    lo, hi = np.quantile(stats, [low, high])
    return float(lo), float(hi)


def trial_differences(ensembles: pd.DataFrame, table: pd.DataFrame, member_cells: pd.DataFrame) -> dict:
    """Per event, the per-trial differences of each row of ``table`` (``compare``'s rows) from its best member,
    trial by trial: ``{"violation": violated(ensemble) - violated(member), "success": success(ensemble) -
    success(member)}``, each an int8 matrix of rows by trials. ``ensembles`` holds the rows' per-trial outcomes
    (``violated_trials``, ``success_trials``) in ``table``'s order."""
    from hjcp.evaluate.subsets import read_bits

    keys = ["subset", "mode", "strategy"]
    if len(ensembles) != len(table) or not (ensembles[keys].to_numpy() == table[keys].to_numpy()).all():
        raise ValueError("the ensembles' per-trial outcomes are not in the order of the compared rows")
    cells = {name: cell.sort_values("trial") for name, cell in member_cells.groupby("controller")}
    out = {"violation": [], "success": []}
    for e, best in zip(ensembles.itertuples(index=False), table.best_member):
        member = cells[best]
        for event, bits, column in (("violation", e.violated_trials, "violated"),
                                    ("success", e.success_trials, "success")):
            mine = read_bits(bits).astype(np.int8)
            theirs = member[column].to_numpy(dtype=bool).astype(np.int8)
            if mine.shape != theirs.shape:
                raise ValueError(f"{e.subset}: {mine.size} trials against {best}'s {theirs.size}")
            out[event].append(mine - theirs)
    return {event: np.array(rows, dtype=np.int8).reshape(len(table), -1) for event, rows in out.items()}


def across_draws(table: pd.DataFrame, differences: dict, margins: dict, seed: int = 0) -> pd.DataFrame:
    """Per mode and strategy over the draws of ``table`` (``compare``'s rows, one per draw and configuration;
    ``differences``: ``trial_differences`` of those rows): mean differences from the best member with 95%
    two-way bootstrap intervals over draws and trials (``two_way_bootstrap``); the share of draws whose
    point differences are within the margins, with a Wilson interval; the share whose paired test rejects
    "worse by a margin" at ``DRAW_LEVEL``; and what costs the ensemble where it falls outside."""
    from hjcp.core.conformal import wilson_interval

    rows = []
    for event, d in differences.items():
        if len(d) != len(table):
            raise ValueError(f"{event}: {len(d)} rows of per-trial differences for {len(table)} compared rows")
    for k, ((mode, strategy), g) in enumerate(table.reset_index(drop=True).groupby(["mode", "strategy"],
                                                                                    sort=False)):
        n = len(g)
        at = g.index.to_numpy()  # positions: the index was reset
        within = (g.violation_difference <= margins["violation"]) & (g.success_difference >= -margins["success"])
        tested = g.noninferiority_p <= DRAW_LEVEL
        row = {"mode": mode, "strategy": strategy, "draws": n}
        for event in ("violation", "success"):
            d = g[f"{event}_difference"].to_numpy(float)
            per_trial = differences[event][at]
            if not np.allclose(per_trial.mean(axis=1), d):
                raise ValueError(f"{mode} {strategy}: the per-trial {event} differences do not average to the "
                                 "compared rows' differences")
            low, high = two_way_bootstrap(per_trial, numpy_stream("draws-bootstrap", int(seed), k,
                                                                  int(event == "success")))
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
             "draws with a 95% two-way bootstrap interval that resamples draws and trials together (a new draw "
             "from this pool on new initial states; not a new pool, and approximate: draws share members). "
             "Within margins: "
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
