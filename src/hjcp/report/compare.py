"""Did a run reproduce the reference? Each headline rate of a run against the same rate of a reference run.

The headline rates are Table 1's (every controller's violation and success rate, ``tables/table1.csv``) and
the primary family's (``tables/primary.csv``: each configuration's and its best member's rates on the primary
stream). A reference is a folder laid out as ``results/`` holding those tables (``reference/`` keeps one, with
the run's commit, config and CPU in ``run.yaml``).

**The test.** Per rate, Fisher's exact test of equal proportions (two-sided; ``scipy.stats.fisher_exact``) on
the two runs' counts, each run's trials taken as independent draws from its controller's rate; Holm over every
rate compared, at family-wise ``LEVEL``. A rate whose adjusted p is at most ``LEVEL`` *differs*; any other is
*consistent*: not rejected, which says only that a difference larger than the one beside it (the shift that
the test at Holm's strictest step detects with 80% power, computed exactly, to 5e-4) is unlikely. Both runs draw their
trials from the same named streams, so their outcomes are positively dependent rather than independent:
Fisher's test is then conservative (it rejects less often than its level), which a reproduction check can
afford.

What it compares is the question a user on another machine asks: the two runs train their own members (floats
differ between CPUs, and DDPG amplifies that), so "consistent" covers the run as a whole, members included,
not one network's rate twice. Violation and success of one controller are nearly complementary; Holm holds
under any dependence between the tests.
"""

from __future__ import annotations

import functools
import os
from pathlib import Path

import numpy as np

from typing import TYPE_CHECKING

from hjcp.core.files import atomic_write
from hjcp.evaluate.coverage import TEST_LEVEL, TEST_POWER

if TYPE_CHECKING:  # pandas only where a function needs it: the plan (and so every job) reads the constants
    import pandas as pd

LEVEL, POWER = TEST_LEVEL, TEST_POWER  # family-wise level and the power of the detectable shift, as the audit's
SHOWN_DIFFERENCES = 8  # rates that differ, named in the summary sentence (every one is in the table)
TABLES = {"table1": "tables/table1.csv", "primary": "tables/primary.csv"}


def headline_rates(folder: str | os.PathLike) -> pd.DataFrame:
    """The headline rates of a results folder (or a reference folder): one row per (table, row, metric) with
    the rate, its trials and its count. Table 1 is required; the primary family's table is read if present."""
    import pandas as pd

    from hjcp.report.tables import table1_label

    folder = Path(folder)
    table1 = folder / TABLES["table1"]
    if not table1.is_file():
        raise FileNotFoundError(f"{folder}: no {TABLES['table1']}; is it a results folder of a finished run?")
    rows = []
    for r in pd.read_csv(table1).itertuples():
        for metric in ("violation", "success"):
            rows.append({"table": "table1", "row": r.controller, "label": table1_label(r.controller, r.label),
                         "metric": metric,
                         "rate": float(getattr(r, f"{metric}_rate")), "trials": int(r.trials), "alpha": float(r.alpha)})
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


def fisher_power(p_run: float, p_reference: float, n_run: int, n_reference: int, level: float) -> float:
    """The exact probability that the two-sided Fisher test at ``level`` rejects when the run's count is
    Binomial(n_run, p_run) and the reference's Binomial(n_reference, p_reference), independent: over every
    total t (Fisher conditions on it), the counts whose conditional p-value is at most ``level``
    (``_fisher_rejects``), weighted by their probability. Outcomes beyond 1e-10 of either binomial's tail are
    left out (a loss of power of at most 4e-10)."""
    from scipy import stats

    n, m = int(n_run), int(n_reference)
    if not level >= 1e-30:  # the counts beyond a total's band are taken as rejected: right above 1e-40 only
        raise ValueError(f"fisher_power: level must be at least 1e-30, got {level!r}")
    a_lo, a_hi = (int(x) for x in stats.binom.ppf([1e-10, 1 - 1e-10], n, p_run))
    b_lo, b_hi = (int(x) for x in stats.binom.ppf([1e-10, 1 - 1e-10], m, p_reference))
    pa = stats.binom.pmf(np.arange(a_lo, a_hi + 1), n, p_run)
    pb = stats.binom.pmf(np.arange(b_lo, b_hi + 1), m, p_reference)
    power = 0.0
    for total in range(a_lo + b_lo, a_hi + b_hi + 1):
        a = np.arange(max(a_lo, total - b_hi), min(a_hi, total - b_lo) + 1)
        first, rejected = _fisher_rejects(n, m, float(level), total)
        inside = (a >= first) & (a < first + rejected.size)
        # a count beyond the total's band is further than 14 standard deviations from its conditional mean:
        # its p-value is below 1e-40, so the test rejects it
        reject = np.where(inside, rejected[np.clip(a - first, 0, rejected.size - 1)], True)
        power += float((pa[a - a_lo] * pb[total - a - b_lo])[reject].sum())
    return power


@functools.lru_cache(maxsize=None)
def _fisher_rejects(n: int, m: int, level: float, total: int) -> tuple[int, np.ndarray]:
    """For one total of the two counts: the first run count of its band and, count by count from there,
    whether Fisher's two-sided test at ``level`` rejects. The band is the total's conditional (hypergeometric)
    law within 14 of its binomial standard deviations, and 10 counts more: the counts beyond hold less than
    1e-40 of it, nothing to a p-value. Cached, since a search for a detectable shift asks for the same totals
    at every step."""
    from scipy import special

    share = n / (n + m)
    spread = 14 * np.sqrt(max(total, 1) * share * (1 - share)) + 10
    a = np.arange(max(0, total - m, int(total * share - spread)), min(n, total, int(total * share + spread)) + 1)
    lc = lambda k, j: special.gammaln(k + 1) - special.gammaln(j + 1) - special.gammaln(k - j + 1)  # noqa: E731
    pmf = np.exp(lc(n, a) + lc(m, total - a) - lc(n + m, total))
    order = np.sort(pmf)
    cumulative = np.cumsum(order)
    # two-sided p of each count: the mass of the counts no more likely than it
    p = cumulative[np.searchsorted(order, pmf * (1 + 1e-7), side="right") - 1]
    return int(a[0]), p <= level


def detectable_difference(rate: float, n_run: int, n_reference: int, level: float, power: float = POWER) -> float:
    """The smallest shift of the run's rate from ``rate`` (the reference's), towards 1/2, at which Fisher's
    two-sided test at ``level`` rejects with probability ``power``: exact (``fisher_power``), to 5e-4. The
    scale of a difference that "consistent" makes unlikely; towards 1/2 is where a violation rises and a
    success falls. NaN where no shift within [0, 1] is detected that often."""
    # Fisher's test is the same for the rate of failures as for successes: one search serves both.
    return _detectable(round(min(rate, 1 - rate), 12), int(n_run), int(n_reference), float(level), float(power))


@functools.lru_cache(maxsize=None)
def _detectable(rate: float, n_run: int, n_reference: int, level: float, power: float) -> float:
    room = 1.0 - rate
    if fisher_power(1.0, rate, n_run, n_reference, level) < power:
        return float("nan")
    low, high = 0.0, room
    while high - low > 5e-4:
        mid = (low + high) / 2
        if fisher_power(rate + mid, rate, n_run, n_reference, level) >= power:
            high = mid
        else:
            low = mid
    return float(high)


def compare(run: str | os.PathLike, reference: str | os.PathLike, level: float = LEVEL) -> pd.DataFrame:
    """Every headline rate that both folders hold, run beside reference, with Fisher's exact p, Holm's
    adjusted p and the verdict (``differs`` or ``consistent``); rates only one of them holds are listed with
    the verdict ``only in run`` or ``only in reference`` and no test."""
    from scipy import stats

    from hjcp.core.inference import holm

    keys = ["table", "row", "metric"]
    ours, theirs = headline_rates(run), headline_rates(reference)
    a, b = (float(rates[rates.table == "table1"].alpha.iloc[0]) for rates in (ours, theirs))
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
        lines[0] += (f" A consistent rate is one the test did not reject: at these trial counts and Holm's "
                     f"strictest step it detects a shift of {tested.detectable.min():.3f} to "
                     f"{tested.detectable.max():.3f} from the reference's rate with {POWER:.0%} power (exact).")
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
