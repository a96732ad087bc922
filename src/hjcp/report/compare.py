"""Did a run reproduce the reference? Each headline rate of a run against the same rate of a reference run.

The headline rates are Table 1's (every controller's violation and success rate, ``tables/table1.csv``) and
the primary family's (``tables/primary.csv``: each configuration's and its best member's rates on the primary
stream). A reference is a folder laid out as ``results/`` holding those tables (``reference/`` keeps one, with
the run's commit, config and CPU in ``run.yaml``).

**The test.** Per rate, Fisher's exact test of equal proportions (two-sided; ``scipy.stats.fisher_exact``) on
the two runs' counts, each run's trials taken as independent draws from its controller's rate; Holm over every
rate compared, at family-wise ``LEVEL``. A rate whose adjusted p is at most ``LEVEL`` *differs*; any other is
*consistent*: not rejected, which says only that a difference larger than the one beside it (the difference
that the test at Holm's strictest step detects with 80% power, from the normal approximation) is unlikely.

What it compares is the question a user on another machine asks: the two runs train their own members (floats
differ between CPUs, and DDPG amplifies that), so "consistent" covers the run as a whole, members included,
not one network's rate twice. Violation and success of one controller are nearly complementary; Holm holds
under any dependence between the tests.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from typing import TYPE_CHECKING

from hjcp.core.files import atomic_write

if TYPE_CHECKING:  # pandas only where a function needs it: the plan (and so every job) reads the constants
    import pandas as pd

LEVEL = 0.05
POWER = 0.8
SHOWN_DIFFERENCES = 8  # rates that differ, named in the summary sentence (every one is in the table)
TABLES = {"table1": "tables/table1.csv", "primary": "tables/primary.csv"}


def headline_rates(folder: str | os.PathLike) -> pd.DataFrame:
    """The headline rates of a results folder (or a reference folder): one row per (table, row, metric) with
    the rate, its trials and its count. Table 1 is required; the primary family's table is read if present."""
    import pandas as pd

    folder = Path(folder)
    table1 = folder / TABLES["table1"]
    if not table1.is_file():
        raise FileNotFoundError(f"{folder}: no {TABLES['table1']}; is it a results folder of a finished run?")
    rows = []
    for r in pd.read_csv(table1).itertuples():
        for metric in ("violation", "success"):
            label = r.label if r.controller.startswith(("ensemble", "nominal")) else f"member {r.label}"
            rows.append({"table": "table1", "row": r.controller, "label": label, "metric": metric,
                         "rate": float(getattr(r, f"{metric}_rate")), "trials": int(r.trials)})
    primary = folder / TABLES["primary"]
    if primary.is_file():
        frame = pd.read_csv(primary)
        for r in frame.itertuples():
            for metric in ("violation", "success"):
                rows.append({"table": "primary", "row": r.configuration, "label": f"ensemble, {r.configuration}",
                             "metric": metric, "rate": float(getattr(r, metric)), "trials": int(r.trials)})
        best = frame.iloc[0] if len(frame) else None
        if best is not None:
            for metric in ("violation", "success"):
                rows.append({"table": "primary", "row": best.best_member, "label": f"best member, {best.best_member}",
                             "metric": metric, "rate": float(best[f"best_{metric}"]), "trials": int(best.trials)})
    out = pd.DataFrame(rows)
    out["count"] = np.rint(out.rate * out.trials).astype(int)
    return out


def detectable_difference(rate: float, n_run: int, n_reference: int, level: float, power: float = POWER) -> float:
    """The difference from ``rate`` that a two-sided test of equal proportions at ``level`` detects with
    probability ``power`` (normal approximation, the variance at the pooled rate): the scale of a difference
    that "consistent" makes unlikely."""
    from scipy import stats

    z = stats.norm.ppf(1 - level / 2) + stats.norm.ppf(power)
    p = min(max(rate, 0.5 / max(n_run, n_reference)), 1 - 0.5 / max(n_run, n_reference))
    return float(z * np.sqrt(p * (1 - p) * (1 / n_run + 1 / n_reference)))


def compare(run: str | os.PathLike, reference: str | os.PathLike, level: float = LEVEL) -> pd.DataFrame:
    """Every headline rate that both folders hold, run beside reference, with Fisher's exact p, Holm's
    adjusted p and the verdict (``differs`` or ``consistent``); rates only one of them holds are listed with
    the verdict ``only in run`` or ``only in reference`` and no test."""
    import pandas as pd
    from scipy import stats

    from hjcp.core.inference import holm

    keys = ["table", "row", "metric"]
    ours, theirs = headline_rates(run), headline_rates(reference)
    a, b = (float(pd.read_csv(Path(f) / TABLES["table1"]).alpha.iloc[0]) for f in (run, reference))
    if not np.isclose(a, b):
        raise ValueError(f"{run}'s Table 1 is at alpha {a:g} and {reference}'s at {b:g}: their rates do not compare")
    both = ours.merge(theirs, on=keys, how="outer", suffixes=("_run", "_reference"), indicator=True)
    both["label"] = both.label_run.fillna(both.label_reference)
    both = both.drop(columns=["label_run", "label_reference"])
    tested = both["_merge"] == "both"
    p = []
    for r in both[tested].itertuples():
        a, n, b, m = int(r.count_run), int(r.trials_run), int(r.count_reference), int(r.trials_reference)
        p.append(float(stats.fisher_exact([[a, n - a], [b, m - b]]).pvalue))
    both["p"], both["adjusted_p"], both["detectable"] = np.nan, np.nan, np.nan
    both.loc[tested, "p"] = p
    if p:
        both.loc[tested, "adjusted_p"] = holm(p)
        strictest = level / len(p)
        both.loc[tested, "detectable"] = [
            detectable_difference(float(r.rate_reference), int(r.trials_run), int(r.trials_reference), strictest)
            for r in both[tested].itertuples()]
    both["difference"] = both.rate_run - both.rate_reference
    both["verdict"] = np.select(
        [both["_merge"] == "left_only", both["_merge"] == "right_only", both.adjusted_p <= level],
        ["only in run", "only in reference", "differs"], "consistent")
    # The reference's order of rows (then the run's), violation before success within a row.
    seen = {k: i for i, k in enumerate(dict.fromkeys(list(zip(theirs.table, theirs.row)) + list(zip(ours.table, ours.row))))}
    both["_order"] = [seen[(t, r)] for t, r in zip(both.table, both.row)]
    both["_metric"] = both.metric.map({"violation": 0, "success": 1})
    both = (both.sort_values(["_order", "_metric"], kind="stable").drop(columns=["_order", "_metric", "_merge"])
            .reset_index(drop=True))
    return both[["table", "row", "label", "metric", "rate_run", "trials_run", "rate_reference", "trials_reference",
                 "difference", "p", "adjusted_p", "detectable", "verdict"]]


def _p(v: float) -> str:
    return "-" if np.isnan(v) else (f"{v:.3g}" if v >= 1e-3 else f"{v:.1e}")


def _rate(v: float) -> str:
    return "-" if np.isnan(v) else f"{v:.3f}"


def compare_markdown(table: pd.DataFrame, run: str, reference: str, level: float = LEVEL) -> str:
    tested = table[table.verdict.isin(["differs", "consistent"])]
    differ = table[table.verdict == "differs"]
    m = len(tested)
    lines = [f"Run `{run}` against the reference `{reference}`: {len(differ)} of {m} headline rates differ "
             f"(Fisher's exact test per rate, Holm over the {m} at family-wise {level:g})."]
    if len(differ):
        shown = SHOWN_DIFFERENCES
        lines[0] += " They are: " + "; ".join(
            f"{r.label} {r.metric} {r.rate_run:.3f} against {r.rate_reference:.3f} ({r.difference:+.3f}, "
            f"adjusted p {_p(r.adjusted_p)})" for r in differ.head(shown).itertuples()) + (
            f"; and {len(differ) - shown} more (the table below)." if len(differ) > shown else ".")
    if m:
        lines[0] += (f" A consistent rate is one the test did not reject: at these trial counts it detects a "
                     f"difference of {tested.detectable.min():.3f} to {tested.detectable.max():.3f} with "
                     f"{POWER:.0%} power (normal approximation, at Holm's strictest step).")
    lonely = table[~table.verdict.isin(["differs", "consistent"])]
    if len(lonely):
        only = lonely.verdict.value_counts()
        lines[0] += " Not compared: " + " and ".join(
            f"{only[v]} rates {v}" for v in ("only in run", "only in reference") if v in only) + \
            " (the two ran other controllers; listed below)."
    lines += ["", "| table | controller | metric | run | reference | difference | p | adjusted p | detectable "
              "| verdict |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in table.itertuples():
        difference = "-" if np.isnan(r.difference) else f"{r.difference:+.3f}"
        detectable = "-" if np.isnan(r.detectable) else f"{r.detectable:.3f}"
        lines.append(f"| {r.table} | {r.label} | {r.metric} | {_rate(r.rate_run)} | {_rate(r.rate_reference)} "
                     f"| {difference} | {_p(r.p)} | {_p(r.adjusted_p)} | {detectable} | {r.verdict} |")
    return "\n".join(lines) + "\n"


def compare_job(run, reference, out_stem) -> None:
    """``out_stem.csv`` and ``out_stem.md``: the comparison of the run's results folder with a reference."""
    table = compare(run, reference)
    stem = Path(out_stem)
    atomic_write(stem.with_suffix(".csv"), lambda tmp: table.to_csv(tmp, index=False, float_format="%.6g"))
    atomic_write(stem.with_suffix(".md"),
                 lambda tmp: Path(tmp).write_text(compare_markdown(table, str(run), str(reference))))
