"""The adaptive table, its findings and docs/adaptive.md's results block (hjcp.report.adaptive), on sequences
made by hand."""

import numpy as np
import pandas as pd
import pytest

from conftest import ROOT
from hjcp.core.conformal import wilson_interval
from hjcp.report import adaptive as A

ALPHA = 0.06


def _rows(controller, mode, q, eta, violated, released, scores, batch=10, shift="none"):
    n = len(violated)
    q = np.broadcast_to(np.asarray(q, dtype=float), (n,))
    scores = np.where(released, scores, np.nan)
    error = np.where(released, (scores > q).astype(float), np.nan)
    return pd.DataFrame({"shift": shift, "controller": controller, "mode": mode, "trial": range(n),
                         "batch": np.arange(n) // batch, "q": q, "eta": eta, "violated": violated,
                         "success": ~np.asarray(violated), "timed_out": False, "released": released,
                         "score": scores, "error": error})


def _sequences(shift="none", stuck=False):
    rng = np.random.default_rng(0)
    n = 40
    violated = np.zeros(n, dtype=bool)
    violated[:4] = True
    released = np.ones(n, dtype=bool)
    scores = rng.uniform(0, 4, n)
    frames = [_rows("member1", "per_member", 2.0, 0.0, violated, released, scores, shift=shift),
              _rows("member1", "closed_loop_tested", 3.0, 0.0, violated, released, scores, shift=shift)]
    q = np.repeat([2.0, 2.5, 3.0, 2.8], 10)
    adaptive_released = released.copy()
    if stuck:
        adaptive_released[10:] = False  # it stopped releasing pi_nom after its first batch
    v = violated.copy()
    v[:2] = False  # two fewer violations than the paper's mode, on the same trials
    frames.append(_rows("member1", "adaptive", q, 0.5, v, adaptive_released, scores, shift=shift))
    return pd.concat(frames, ignore_index=True)


def test_the_table_counts_rates_coverage_and_the_bound_by_hand():
    frame = _sequences()
    t = A.adaptive_table(frame, {"violation": 0.005, "success": 0.01})
    assert list(t["mode"]) == ["per_member", "closed_loop_tested", "adaptive"]  # the registry's order
    paper, tested, adaptive = (t.iloc[i] for i in range(3))
    released = frame[frame["mode"] == "per_member"]
    errors = int((released.score > 2.0).sum())
    assert paper.errors == errors and paper.miscoverage == pytest.approx(errors / 40)
    assert (paper.miscoverage_low, paper.miscoverage_high) == pytest.approx(wilson_interval(errors, 40))
    assert paper.violation_rate == pytest.approx(0.1) and np.isnan(paper.bound)
    # adaptive: B is the largest of q_1 and the scores, n_max the largest batch, N every release state
    a = frame[frame["mode"] == "adaptive"]
    b, low = max(2.0, a.score.max()), min(2.0, a.score.min())
    assert adaptive.bound == pytest.approx((b - low + 0.5 * 10) / (0.5 * 40))
    assert np.isnan(adaptive.miscoverage_low) and adaptive.q_start == 2.0 and adaptive.q_end == 2.8
    # paired on the same trials: two violations fewer than either fixed mode
    assert adaptive.paper_violation_difference == pytest.approx(-0.05)
    assert adaptive.tested_violation_difference == pytest.approx(-0.05)
    assert adaptive.paper_violation_difference_low < -0.05 < adaptive.paper_violation_difference_high
    assert np.isnan(paper.paper_violation_difference) and tested.paper_violation_difference == 0.0


def test_the_findings_are_worded_by_what_stands_behind_them():
    frame = pd.concat([_sequences(), _sequences("hard_start", stuck=True)], ignore_index=True)
    frame = pd.concat([frame, frame.assign(controller=frame.controller.replace("member1", "ensemble1-2_multiple"))],
                      ignore_index=True)
    t = A.adaptive_table(frame, {"violation": 0.005, "success": 0.01})
    sentences = A.adaptive_sentences(t, ALPHA)
    ensemble = next(s for s in sentences if s.startswith("none, ensemble1-2_multiple: `adaptive`"))
    a = t[(t["shift"] == "none") & (t.controller == "ensemble1-2_multiple") & (t["mode"] == "adaptive")].iloc[0]
    gap = abs(a.miscoverage - ALPHA)
    assert gap <= a.bound and f"holds: |miscoverage - alpha| = {gap:.3f} <= {a.bound:.3f}" in ensemble
    paper = t[(t["shift"] == "none") & (t.controller == "ensemble1-2_multiple") & (t["mode"] == "per_member")].iloc[0]
    where = "above" if paper.miscoverage_low > ALPHA else "below" if paper.miscoverage_high < ALPHA else "around"
    assert f"per_member {paper.miscoverage:.3f} [{paper.miscoverage_low:.3f}, {paper.miscoverage_high:.3f}] " \
           f"(its interval {where} alpha)" in ensemble and "no test" in ensemble
    assert any("paired on 40 trials" in s and "violation -0.050 [" in s and "approximate" in s for s in sentences)
    fewer = next(s for s in sentences if s.startswith("hard_start, members"))
    assert "fewer releases are fewer observations" in fewer and "released pi_nom in 10 of 40 trials" in fewer
    assert "fewer releases" not in next(s for s in sentences if s.startswith("none, members"))
    assert "holds" not in " ".join(s for s in sentences if "paired" in s)  # a difference is never said to hold


def test_a_bound_that_the_run_exceeds_is_said_to_be_exceeded():
    """The verdict is computed, not assumed: a table whose radius is below the gap says so."""
    t = A.adaptive_table(pd.concat([_sequences(), _sequences().assign(controller="ensemble1-2_multiple")]),
                         {"violation": 0.005, "success": 0.01})
    row = (t.controller == "ensemble1-2_multiple") & (t["mode"] == "adaptive")
    t.loc[row, "bound"] = 0.0001
    text = next(s for s in A.adaptive_sentences(t, ALPHA) if s.startswith("none, ensemble1-2_multiple: `adaptive`"))
    assert "is exceeded" in text and "its conditions were not met" in text and "holds" not in text


def test_the_pages_block_is_what_the_generator_writes_from_the_reference_run(monkeypatch):
    monkeypatch.chdir(ROOT)
    page = (ROOT / "docs/adaptive.md").read_text()
    assert A.BEGIN in page and A.END in page
    assert A.update_doc(page, "reference/adaptive") == page, (
        "docs/adaptive.md's results block is stale: python -m hjcp.report.adaptive --doc docs/adaptive.md "
        "reference/adaptive")


def test_a_reference_of_the_target_keeps_its_table_and_its_own_seconds(tmp_path):
    results = tmp_path / "results"
    (results / "tables").mkdir(parents=True)
    t = A.adaptive_table(_sequences(), {"violation": 0.005, "success": 0.01})
    t.to_csv(results / A.TABLE, index=False)
    for relative, seconds in {"adaptive/none.tsv": 100.0, "train/seed1.tsv": 500.0}.items():
        (results / "benchmarks" / relative).parent.mkdir(parents=True, exist_ok=True)
        (results / "benchmarks" / relative).write_text(f"s\th:m:s\n{seconds}\t0:00:01\n")
    config = {"tables": {"alpha": ALPHA}, "adaptive": {"step": 0.1, "batch": 10}}
    config_file = tmp_path / "config.yaml"
    import yaml

    config_file.write_text(yaml.safe_dump(config))
    assert A.main(["--make-reference", str(results), str(tmp_path / "ref"), "--commit", "abc1234def",
                   "--config", str(config_file), "--wall", "3 min"]) == 0
    run = yaml.safe_load((tmp_path / "ref/run.yaml").read_text())
    assert run["job_seconds"] == {"adaptive": 100.0} and run["command"] == "snakemake -c2 adaptive"
    block = A.doc_block(tmp_path / "ref")
    assert block.startswith(A.BEGIN) and block.endswith(A.END)
    assert "at commit abc1234" in block and ": 3 min; its sequences 100 job-seconds" in block
    assert "| member1 | adaptive |" in block
    with pytest.raises(ValueError, match="no results block"):
        A.update_doc("# a page\n", tmp_path / "ref")
    assert A.main(["--make-reference", str(tmp_path / "empty"), str(tmp_path / "ref2"), "--commit", "x",
                   "--config", str(config_file)]) == 2
