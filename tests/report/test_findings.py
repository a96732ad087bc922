"""The findings (hjcp.report.findings): each sentence from small synthetic tables whose verdicts are known, worded
by its test, and the README's results block, exactly as the generator writes it from the reference run."""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hjcp.report import findings as F

ROOT = Path(__file__).resolve().parents[2]


def _wilson(k: int, n: int) -> tuple[float, float]:
    z = 1.959963984540054
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return centre - half, centre + half


def _table1_row(controller, label, violations, successes, n=1000, q_hat=np.nan, mode=None, strategy=None):
    vl, vh = _wilson(violations, n)
    sl, sh = _wilson(successes, n)
    return {"controller": controller, "label": label, "alpha": 0.06, "trials": n,
            "violation_rate": violations / n, "violation_low": vl, "violation_high": vh,
            "success_rate": successes / n, "success_low": sl, "success_high": sh, "safe_fraction": 0.5,
            "q_hat": q_hat, "paper_violation": np.nan, "paper_success": np.nan, "paper_q_hat": np.nan,
            "strategy": strategy, "mode": mode}


def _table1():
    return pd.DataFrame([
        _table1_row("member1", "1", 7, 993, q_hat=5.4, mode="per_member"),
        _table1_row("member2", "2", 32, 967, q_hat=2.9, mode="per_member"),
        _table1_row("member1_closed_loop_tested", "1, closed_loop_tested", 9, 990, q_hat=6.5,
                    mode="closed_loop_tested"),
        _table1_row("ensemble1-2_multiple", "ensemble 1-2 multiple", 16, 984, mode="per_member", strategy="multiple"),
        _table1_row("nominal", "pi_nom only", 515, 485),
    ])


def _audit_rows(policy, mode, strategy, rejected_at, alphas=(0.02, 0.06, 0.1), detectable=0.029, n=900):
    return [{"policy": policy, "kind": "member" if policy.startswith("member") else "ensemble", "mode": mode,
             "strategy": strategy, "alpha": a, "deployed": 0.9, "deployed_n": n,
             "deployed_rejected": a in rejected_at, "deployed_detectable": detectable + a / 10}
            for a in alphas]


def test_an_audit_that_rejects_says_at_how_many_alphas_and_one_that_does_not_says_what_it_could_detect():
    assert F.audit_sentence("member 1", 13, 7, 0.03, 0.06) == (
        "member 1: coverage >= 1 - alpha rejected at 7 of 13 alphas (Holm over the policy's alphas, family-wise "
        "0.05).")
    assert F.audit_sentence("member 1", 13, 0, 0.0291, 0.06) == (
        "member 1: not rejected at any of 13 alphas; the test detects a shortfall of 0.029 with 80% power "
        "at alpha 0.06.")
    assert "holds" not in F.audit_sentence("x", 1, 0, 0.1, 0.06)
    assert F.audit_sentence("member 1", 13, 0, float("nan"), 0.06) == (
        "member 1: not rejected at any of 13 alphas; too few states at alpha 0.06 for it to detect any shortfall "
        "with 80% power.")


def test_the_audit_section_groups_members_and_words_each_group_by_its_verdicts():
    c = pd.DataFrame(
        _audit_rows("member1", "per_member", np.nan, {0.02, 0.06, 0.1})
        + _audit_rows("member2", "per_member", np.nan, {0.1})
        + _audit_rows("member3", "per_member", np.nan, set())
        + _audit_rows("member1_closed_loop_tested", "closed_loop_tested", np.nan, set())
        + _audit_rows("member2_closed_loop_tested", "closed_loop_tested", np.nan, set(), alphas=(0.06, 0.1))
        + _audit_rows("ensemble1-3_multiple", "per_member", "multiple", set())
        + _audit_rows("ensemble1-3_single", "per_member", "single", set())
        + [{**r, "deployed_n": 0, "deployed_rejected": False} for r in
           _audit_rows("ensemble1-3_multiple_joint", "joint", "multiple", set())])
    s = F.coverage_section(c, 0.06)
    assert s.sentences == [
        "members 1 and 2 in the paper's mode: coverage >= 1 - alpha rejected at 3 and 1 of 3 alphas respectively "
        "(Holm over each policy's alphas, family-wise 0.05).",
        "member 3 in the paper's mode: not rejected at any of 3 alphas; the test detects a shortfall of 0.035 with "
        "80% power at alpha 0.06.",
        "ensemble 1-3 `multiple` and `single` in the paper's mode: not rejected at any of 3 alphas; the tests "
        "detect a shortfall of 0.035 with 80% power at alpha 0.06.",
        "members 1 and 2 in `closed_loop_tested`: not rejected at any of the 2 to 3 alphas each was tested at; the "
        "tests detect a shortfall of 0.035 with 80% power at alpha 0.06.",
        "1 policy never handed control to pi_nom at any alpha, so (b) has nothing to test for it.",
    ]
    # a policy without the states to detect anything is said to, not lent the others' power
    c.loc[(c.policy == "member2_closed_loop_tested") & (c.alpha == 0.06), "deployed_detectable"] = np.nan
    assert F.coverage_section(c, 0.06).sentences[3] == (
        "members 1 and 2 in `closed_loop_tested`: not rejected at any of the 2 to 3 alphas each was tested at; at "
        "alpha 0.06, 1 of them had too few states to detect any shortfall with 80% power, the others a shortfall of "
        "0.035 to 0.035.")
    # closed_loop_tested at tables.alpha only (evaluation.rollout_every_alpha: false): "the one alpha", not "1 alphas"
    one = pd.DataFrame(_audit_rows("member1_closed_loop_tested", "closed_loop_tested", np.nan, set(), alphas=(0.06,))
                       + _audit_rows("member2_closed_loop_tested", "closed_loop_tested", np.nan, set(), alphas=(0.06,)))
    assert F.coverage_section(one, 0.06).sentences == [
        "members 1 and 2 in `closed_loop_tested`: not rejected at the one alpha; the tests detect a shortfall of "
        "0.035 with 80% power at alpha 0.06."]


def test_a_confirmatory_contrast_is_shown_or_not_shown_non_inferior_never_said_to_hold():
    yes = F.noninferiority_sentence("`single`", True, 0.0173, 0.001)
    no = F.noninferiority_sentence("`multiple`", False, 1.0, 0.001)
    assert yes == "`single`: shown non-inferior within the margins (adjusted p = 0.0173)"
    assert no == ("`multiple`: not shown non-inferior (adjusted p = 1; one agreeing with its member on every trial "
                  "would get p = 0.001)")
    assert "holds" not in yes + no


def _primary(verdicts, adjusted):
    rows = []
    for i, (v, p) in enumerate(zip(verdicts, adjusted)):
        rows.append({"configuration": f"conf{i}", "best_member": "member1", "trials": 16000, "violation": 0.012,
                     "best_violation": 0.0096, "success": 0.98, "best_success": 0.99,
                     "violation_difference": 0.0027, "violation_bound": 0.004, "success_difference": -0.004,
                     "success_bound": -0.0054, "p": p, "adjusted_p": p, "power": 0.9 + i / 100,
                     "agreement_p": 0.001, "verdict": "shown non-inferior" if v else "not shown non-inferior"})
    return pd.DataFrame(rows)


def test_the_primary_section_counts_the_verdicts_and_states_the_power_and_the_floor():
    plan = {"level": 0.05, "margins": {"violation": 0.005, "success": 0.01}, "best_member": "member1",
            "trials": 16000, "power_target": 0.8}
    s = F.primary_section(_primary([True, False], [0.0173, 1.0]), plan)
    assert s.sentences[0] == (
        "1 of 2 configurations of the full ensemble shown non-inferior to its best member, member 1, within 0.005 "
        "in violation and 0.01 in success (Holm, family-wise 0.05). Planned at the discordances of the evaluation "
        "trials, each contrast's power at this size is 0.90 or more, and an ensemble agreeing with its member on "
        "every trial would get p = 0.001 against Holm's strictest threshold 0.025: a contrast whose ensemble is "
        "exactly as good as its member is shown non-inferior with probability at least 0.90.")
    assert s.sentences[1] == ("`conf0`: shown non-inferior within the margins (adjusted p = 0.0173); violation "
                              "+0.0027 (one-sided 95% bound +0.0040), success -0.0040 (bound -0.0054).")
    assert s.sentences[2].startswith("`conf1`: not shown non-inferior (adjusted p = 1; one agreeing with its member")
    # each way the family can fall short, alone, then both
    weak_power = _primary([False, False], [1.0, 1.0]).assign(power=[0.95, 0.7996])
    assert F.primary_section(weak_power, plan).sentences[0].endswith(
        "each contrast's power at this size is 0.79 or more, and an ensemble agreeing with its member on every "
        "trial would get p = 0.001 against Holm's strictest threshold 0.025: `conf1` has power below 0.8, so those "
        "non-rejections say little.")
    high_tie = _primary([False, False], [1.0, 1.0]).assign(agreement_p=0.43)
    assert F.primary_section(high_tie, plan).sentences[0].endswith(
        ": even full agreement cannot reach Holm's strictest threshold, so those non-rejections say little.")
    both = _primary([False, False], [1.0, 1.0]).assign(power=0.3, agreement_p=0.43)
    assert F.primary_section(both, plan).sentences[0].endswith(
        ": `conf0` and `conf1` have power below 0.8; even full agreement cannot reach Holm's strictest threshold, "
        "so those non-rejections say little.")
    with pytest.raises(ValueError, match="no contrasts"):
        F.primary_section(_primary([], []), plan)


def test_guarantees_hold_at_their_confidence_and_a_risk_search_that_found_nothing_says_so():
    assert F.certificate_sentence("member 1", 0.99031, 5000, 0.05) == (
        "member 1: P(safe) >= 0.9903 holds with confidence 0.95 (Theorem 1 on 5,000 fresh trials).")
    assert F.risk_sentence("members", None, 0.02, 0.05, None, None, 5000) == (
        "members: no alpha it was tested at passed Learn then Test at epsilon = 0.02.")
    assert F.risk_sentence("member 1", 0.1, 0.02, 0.05, 0.011, 0.9852, 5000) == (
        "member 1: alpha = 0.1, where trial violation <= 0.02 holds with confidence 0.95; on 5,000 fresh trials, "
        "violation 0.0110 and P(safe) >= 0.9852 (Theorem 1, the same confidence).")


def test_table1s_sentences_say_whether_every_members_interval_lies_below_pi_noms():
    s = F.table1_section(_table1())
    assert s.title == "Table 1 at alpha = 0.06 (1,000 trials per controller, 95% Wilson intervals)"
    assert s.sentences == [
        "pi_nom alone violates in 0.515 [0.484, 0.546] of trials.",
        "The members in the paper's mode violate in 0.007 to 0.032 (the highest, member 2: 0.032 [0.023, 0.045]); "
        "every one's 95% interval lies below pi_nom's (intervals only, no test).",
        "The members in `closed_loop_tested` violate in 0.009 to 0.009 (the highest, member 1 in "
        "`closed_loop_tested`: 0.009 [0.005, 0.017]); every one's 95% interval lies below pi_nom's (intervals only, "
        "no test)."]
    close = _table1()
    close.loc[close.controller == "member2", ["violation_rate", "violation_high"]] = [0.5, 0.53]
    assert F.table1_section(close).sentences[1].endswith(
        "not every one's 95% interval lies below pi_nom's (intervals only, no test).")


def test_the_exploratory_family_is_labelled_and_states_what_a_tie_gets():
    t = pd.DataFrame({"non_inferior": [False] * 155 + [True], "agreement_p": [0.0425] * 156})
    assert F.subsets_section(t).sentences == [
        "Exploratory (every subset, mode and strategy, on the evaluation trials): 1 of 156 shown non-inferior to "
        "their best member (Benjamini-Hochberg at 0.05); a tie with the member gets p = 0.0425 at this size, where "
        "the k-th smallest of the 156 p-values must be at most 0.05 x k / 156."]


def _folder(tmp_path) -> Path:
    (tmp_path / "tables").mkdir()
    (tmp_path / "coverage").mkdir()
    (tmp_path / "primary").mkdir()
    _table1().to_csv(tmp_path / "tables/table1.csv", index=False)
    pd.DataFrame(_audit_rows("member1", "per_member", np.nan, {0.06})).to_csv(tmp_path / "coverage/summary.csv",
                                                                             index=False)
    _primary([False], [0.2]).to_csv(tmp_path / "tables/primary.csv", index=False)
    (tmp_path / "primary/plan.json").write_text(json.dumps(
        {"level": 0.05, "margins": {"violation": 0.005, "success": 0.01}, "best_member": "member1", "trials": 16000}))
    return tmp_path


def test_findings_read_what_a_folder_holds_and_only_what_a_job_declared(tmp_path):
    folder = _folder(tmp_path)
    titles = [s.title.split(" (")[0] for s in F.findings(folder)]
    assert titles == ["Table 1 at alpha = 0.06", "The bound where the filter acts", "The primary comparison"]
    only = [s.title.split(" (")[0] for s in F.findings(folder, ["tables/table1.csv", "tables/primary.csv",
                                                                 "primary/plan.json"])]
    assert only == ["Table 1 at alpha = 0.06", "The primary comparison"]
    with pytest.raises(FileNotFoundError, match="no tables/table1.csv"):
        F.findings(tmp_path / "nothing")
    (folder / "primary/plan.json").unlink()  # a primary table without its plan is refused, not left out
    with pytest.raises(FileNotFoundError, match="without its plan"):
        F.findings(folder)


def test_the_findings_job_writes_every_sentence_and_nothing_that_says_holds_for_a_non_rejection(tmp_path):
    folder = _folder(tmp_path)
    tables = [folder / p for p in ("tables/table1.csv", "coverage/summary.csv", "tables/primary.csv",
                                   "primary/plan.json")]
    F.findings_job(tables, folder / "findings.md", root=folder)
    text = (folder / "findings.md").read_text()
    for section in F.findings(folder):
        assert f"## {section.title}" in text
        for sentence in section.sentences:
            assert f"- {sentence}" in text
    assert "holds" not in text  # no certificate or risk table here: nothing is guaranteed


def test_the_readme_block_is_what_the_generator_writes_from_the_reference_run(monkeypatch):
    monkeypatch.chdir(ROOT)  # the block names the reference folder as the command gives it
    readme = (ROOT / "README.md").read_text()
    assert F.BEGIN in readme and F.END in readme
    assert F.update_readme(readme, "reference/highway") == readme, (
        "README's results block is stale: python -m hjcp.report.findings --readme README.md reference/highway")


def test_a_readme_without_its_markers_is_refused(tmp_path):
    with pytest.raises(ValueError, match="no results block"):
        F.update_readme("# a README\n", tmp_path)


def test_job_seconds_add_each_stages_benchmarks_and_a_reference_keeps_them(tmp_path):
    bench = tmp_path / "results" / "benchmarks"
    for relative, seconds in {"train/seed1.tsv": 100.25, "train/seed2.tsv": 50.5, "eval/member1.tsv": 7.0,
                              "results_page.tsv": 1.25}.items():
        (bench / relative).parent.mkdir(parents=True, exist_ok=True)
        (bench / relative).write_text(f"s\th:m:s\tmax_rss\n{seconds}\t0:00:01\t1.0\n")
    assert F.job_seconds(tmp_path / "results") == {"train": 150.8, "eval": 7.0, "results_page": 1.2}
    _folder(tmp_path / "results")
    F.make_reference(tmp_path / "results", tmp_path / "reference", commit="abc1234def", command="make run",
                     config={"seeds": [1]}, rate="100 updates/s", wall="5 min")
    block = F.readme_block(tmp_path / "reference")
    assert "at commit abc1234 (`config.yaml`)" in block and "100 updates/s" in block and ": 5 min;" in block
    assert "159 job-seconds, of which training 151" in block
    assert block.startswith(F.BEGIN) and block.endswith(F.END)
