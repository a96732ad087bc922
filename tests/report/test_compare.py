"""Did a run reproduce the reference (hjcp.report.compare)? A run against itself agrees everywhere; a copy with one
rate moved past its interval is flagged at exactly that rate; Fisher's p against a hand enumeration."""

import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hjcp.report import compare as C
from hjcp.report.findings import SOURCES

ROOT = Path(__file__).resolve().parents[2]
REFERENCE = ROOT / "reference" / "highway"


def _fisher_by_hand(a: int, n: int, b: int, m: int) -> float:
    """Two-sided Fisher: the sum of the hypergeometric probabilities no larger than the observed table's."""
    total = a + b

    def prob(x):
        return math.comb(n, x) * math.comb(m, total - x) / math.comb(n + m, total)

    observed = prob(a)
    lo, hi = max(0, total - m), min(n, total)
    return sum(prob(x) for x in range(lo, hi + 1) if prob(x) <= observed * (1 + 1e-7))


def _run(tmp_path, name, rates):
    folder = tmp_path / name
    (folder / "tables").mkdir(parents=True)
    rows = [{"controller": c, "label": c, "alpha": 0.06, "trials": n, "violation_rate": v / n, "success_rate": s / n}
            for c, (v, s, n) in rates.items()]
    pd.DataFrame(rows).to_csv(folder / "tables/table1.csv", index=False)
    return folder


RATES = {"member1": (7, 993, 1000), "member2": (32, 967, 1000), "nominal": (515, 485, 1000)}


def test_fishers_p_is_the_hand_enumeration():
    for a, n, b, m in [(2, 10, 8, 10), (7, 1000, 30, 1000), (0, 50, 3, 60)]:
        from scipy import stats

        assert stats.fisher_exact([[a, n - a], [b, m - b]]).pvalue == pytest.approx(_fisher_by_hand(a, n, b, m),
                                                                                    rel=1e-9)


def test_a_run_against_itself_agrees_everywhere(tmp_path):
    run = _run(tmp_path, "run", RATES)
    table = C.compare(run, run)
    assert len(table) == 6 and (table.verdict == "consistent").all()
    assert np.allclose(table.p, 1.0) and np.allclose(table.difference, 0.0)


def test_one_rate_moved_past_its_interval_is_the_only_one_flagged(tmp_path):
    reference = _run(tmp_path, "reference", RATES)
    moved = dict(RATES, member1=(40, 960, 1000))  # violation 0.007 -> 0.040, past its [0.003, 0.014]
    moved["member2"] = (28, 971, 1000)  # within its interval: noise, not a difference
    table = C.compare(_run(tmp_path, "run", moved), reference)
    flagged = table[table.verdict == "differs"]
    assert list(zip(flagged.row, flagged.metric)) == [("member1", "violation"), ("member1", "success")]
    text = C.compare_markdown(table, "run", "reference")
    assert text.startswith("Run `run` against the reference `reference`: 2 of 6 headline rates differ")
    assert "member1 violation 0.040 against 0.007 (+0.033" in text


def test_rates_that_only_one_side_holds_are_listed_untested(tmp_path):
    reference = _run(tmp_path, "reference", RATES)
    fewer = {k: v for k, v in RATES.items() if k != "member2"}
    table = C.compare(_run(tmp_path, "run", fewer), reference)
    assert set(table[table.verdict == "only in reference"].row) == {"member2"}
    assert table[table.verdict == "only in reference"].p.isna().all()
    # Holm over the four tested rates only
    assert (table[table.verdict == "consistent"].adjusted_p == 1.0).all()


@pytest.mark.parametrize("n,m,p_run,p_reference,level", [(30, 40, 0.3, 0.1, 0.05), (25, 25, 0.9, 0.1, 0.01),
                                                        (40, 30, 0.02, 0.2, 0.05), (50, 50, 0.1, 0.1, 0.05)])
def test_fishers_power_is_the_sum_over_every_outcome_that_rejects(n, m, p_run, p_reference, level):
    from scipy import stats

    brute = sum(stats.binom.pmf(x, n, p_run) * stats.binom.pmf(y, m, p_reference)
                for x in range(n + 1) for y in range(m + 1)
                if stats.fisher_exact([[x, n - x], [y, m - y]]).pvalue <= level)
    assert C.fisher_power(p_run, p_reference, n, m, level) == pytest.approx(brute, abs=1e-8)


def test_the_detectable_shift_is_where_fishers_power_reaches_80_percent():
    level = 0.05 / 56
    d = C.detectable_difference(0.007, 1000, 1000, level)
    assert C.fisher_power(0.007 + d, 0.007, 1000, 1000, level) >= 0.8
    assert C.fisher_power(0.007 + d - 5e-4, 0.007, 1000, 1000, level) < 0.8
    assert C.detectable_difference(0.993, 1000, 1000, level) == d  # a success rate is a failure rate mirrored
    # where the normal approximation would promise 80%, Fisher's exact test is well short of it
    assert C.fisher_power(0.0225, 0.007, 1000, 1000, level) < 0.35


def test_a_folder_without_table1_gets_one_line(tmp_path):
    with pytest.raises(FileNotFoundError, match="no tables/table1.csv"):
        C.compare(tmp_path, tmp_path)
    out = subprocess.run([sys.executable, "-m", "hjcp.pipeline.cli", "compare", str(tmp_path), str(tmp_path)],
                         capture_output=True, text=True)
    assert out.returncode == 2 and out.stderr.count("\n") == 1 and "no tables/table1.csv" in out.stderr


@pytest.mark.skipif(not (REFERENCE / SOURCES["table1"]).is_file(), reason="no reference run in this checkout")
def test_the_reference_against_itself_and_against_a_copy_with_one_rate_moved(tmp_path, monkeypatch):
    monkeypatch.setattr(C, "detectable_difference", lambda *args: 0.01)  # the verdicts alone; tested above
    copy = tmp_path / "copy"
    shutil.copytree(REFERENCE, copy)
    t1 = pd.read_csv(copy / "tables/table1.csv")
    assert (C.compare(REFERENCE, REFERENCE).verdict == "consistent").all()
    row = t1.index[t1.controller == "member1"][0]
    t1.loc[row, "violation_rate"] = min(1.0, t1.loc[row, "violation_high"] + 0.03)
    t1.to_csv(copy / "tables/table1.csv", index=False)
    table = C.compare(copy, REFERENCE)
    flagged = table[table.verdict == "differs"]
    assert list(zip(flagged.table, flagged.row, flagged.metric)) == [("table1", "member1", "violation")]
