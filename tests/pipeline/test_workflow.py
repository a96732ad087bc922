"""The Snakemake workflow: the Snakefile plans the plan's jobs, lint and layout, the SLURM profile, and a real smoke
run of the whole DAG with what it writes."""

import math
import re
from collections import Counter

import pandas as pd
import pytest
import yaml

from conftest import (ROOT, SMOKE, SMOKE_ALPHAS, SMOKE_CONFIG, SMOKE_FULL, SMOKE_RESULTS,
                      SMOKE_SEEDS, SMOKE_SUBSETS, copy_workflow, snakemake, workflow_config)
from hjcp.pipeline.plan import Plan


def dry_run(*args, cwd=ROOT) -> dict[tuple[str, tuple[str, ...]], dict]:
    """Every job of a dry run, read from its job blocks: (rule, its sorted outputs) -> its inputs in order, its
    wildcards and its priority."""
    out = snakemake("-n", *args, cwd=cwd).stdout
    jobs = {}
    for rule, block in re.findall(r"^(?:local)?rule (\w+):\n((?:    .*\n)+)", out, flags=re.M):
        fields = dict(re.findall(r"^    (\w+): (.*)$", block, flags=re.M))
        outputs = tuple(sorted(fields["output"].split(", "))) if "output" in fields else ()
        jobs[(rule, outputs)] = {"inputs": tuple(fields["input"].split(", ")) if "input" in fields else (),
                                 "wildcards": fields.get("wildcards", ""),
                                 "priority": int(fields.get("priority", 0))}
    return jobs


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    return copy_workflow(tmp_path_factory.mktemp("fresh"))


DRY_RUNS = {"default": (), "smoke": ("tests/smoke.yaml",), "double integrator": ("configs/double_integrator.yaml",)}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(DRY_RUNS))
def test_the_snakefile_plans_exactly_the_jobs_of_the_plan(fresh, name):
    """One dry run per config: Snakemake's jobs are the plan's (hjcp.pipeline.plan, whose planning
    tests/pipeline/test_plan.py holds), each with the same outputs and inputs, and the members first."""
    overlays = DRY_RUNS[name]
    plan = Plan(workflow_config(*overlays))
    targets = ("all", "deployment", "draws", "adaptive")
    planned = {(j.rule, tuple(sorted(j.outputs))): j.inputs for j in plan.jobs(*targets)}  # inputs in order
    args = [a for overlay in overlays for a in ("--configfile", str(ROOT / overlay))]
    found = dry_run(*targets, *args, cwd=fresh)
    assert {k: v["inputs"] for k, v in found.items()} == planned
    priorities = {int(v["wildcards"].removeprefix("seed=")): v["priority"] for (rule, _), v in found.items()
                  if rule == "train"}
    assert priorities == {s: plan.train_priority(s) for s in priorities}
    assert {v["priority"] for (rule, _), v in found.items() if rule not in ("train", "calibrate")} == {0}


def test_smoke_run_writes_every_table_and_figure(smoke_run):
    r = smoke_run / SMOKE_RESULTS
    for table in ("table1", "table2"):
        for ext in ("csv", "md", "tex"):
            assert (r / "tables" / f"{table}.{ext}").stat().st_size > 0
    figures = ["fig2_robustness", "fig3a_strategies", "fig3b_certificate", "fig4_env", "value_slice", "member_curves",
               "coverage_validity", "subsets"]
    figures += [f"member{s}_{k}" for s in SMOKE_SEEDS for k in ("training", "scores")]
    for fig in figures:
        for ext in ("pdf", "png"):
            assert (r / "figures" / f"{fig}.{ext}").stat().st_size > 1000
    audit = pd.read_csv(r / "coverage/summary.csv")
    # Every member in the paper's mode and the full ensemble in each of the three modes from scores and two
    # strategies, at every alpha of the smoke config; closed_loop_tested (members and the ensemble) at tables.alpha
    # only, the one alpha at which `all` runs it (evaluation.rollout_every_alpha: false)
    n = len(SMOKE_SEEDS)
    modes = {"per_member", "bonferroni", "joint", "closed_loop_tested"}
    assert set(audit["mode"]) == modes and len(audit) == len(SMOKE_ALPHAS) * (n + 3 * 2) + (n + 2)
    assert set(audit[audit["mode"] == "closed_loop_tested"].alpha) == {0.06}
    subsets = pd.read_csv(r / "tables/subsets.csv")
    n_subsets = 2 ** n - n - 1  # every subset of two or more members
    assert len(subsets) == n_subsets * 3 * 2 and subsets.subset.nunique() == n_subsets  # every mode and strategy
    risk = pd.read_csv(r / "tables/risk.csv")
    assert len(risk) == 2 * n + 2 * 4
    # the primary family: the full ensemble in each of its 8 configurations, on at most primary.max_trials
    primary = pd.read_csv(r / "tables/primary.csv")
    assert len(primary) == 8 and primary.configuration.nunique() == 8
    assert (primary.trials <= 200).all() and set(primary.verdict) <= {"shown non-inferior", "not shown non-inferior"}
    # the deployment target: every member and the ensemble in each rollout mode beside the modes of `all`; its own
    # audit covers both rollout modes at every alpha: closed_loop, which `all` lacks, and closed_loop_tested
    deployment = pd.read_csv(r / "tables/deployment.csv")
    rollout = ["closed_loop", "closed_loop_tested"]
    assert set(deployment["mode"]) == {"per_member", "bonferroni", "joint", *rollout}
    assert len(deployment[deployment["mode"].isin(rollout)]) == 2 * (n + 2)
    audit = pd.read_csv(r / "coverage/deployment/summary.csv")
    assert len(audit) == len(SMOKE_ALPHAS) * 2 * (n + 2) and set(audit["mode"]) == set(rollout)
    draws = pd.read_csv(r / "draws/draws.csv")
    smoke = yaml.safe_load(SMOKE.read_text())
    assert draws.subset.nunique() == smoke["draws"]["count"]
    assert (r / "tables/draws.md").stat().st_size > 0 and (r / "figures/draws.png").stat().st_size > 1000
    # the adaptive target: each distribution, every member in three modes and the ensemble in four, same trials
    adaptive = pd.read_csv(r / "tables/adaptive.csv")
    assert list(dict.fromkeys(adaptive["shift"])) == ["none", "hard_start", "lateral"]
    assert len(adaptive) == 3 * (3 * n + 4) and (adaptive.trials == smoke["adaptive"]["trials"]).all()
    assert (r / "figures/adaptive.png").stat().st_size > 1000
    assert not list(r.rglob("*.tmp"))  # nothing half-written left behind


def test_smoke_tables_have_the_papers_rows_and_columns(smoke_run):
    t1 = pd.read_csv(smoke_run / SMOKE_RESULTS / "tables/table1.csv")
    full = SMOKE_FULL
    modes = [f"ensemble{full}_multiple", f"ensemble{full}_single"] + [
        f"ensemble{full}_{st}_{mode}" for mode in ("bonferroni", "joint", "closed_loop_tested")
        for st in ("multiple", "single")]
    tested = [f"member{s}_closed_loop_tested" for s in SMOKE_SEEDS]  # after the paper's member rows
    assert t1.controller.tolist() == [f"member{s}" for s in SMOKE_SEEDS] + tested + modes + ["nominal"]
    # The paper's numbers belong to its five members (tests/report/test_tables.py); beside these, pi_nom's only.
    assert t1.paper_violation.iloc[:-1].isna().all() and t1.paper_violation.iloc[-1] == 0.46
    tex = (smoke_run / SMOKE_RESULTS / "tables/table1.tex").read_text()
    for row in ("Violation", "Success", r"$\hat{q}(\alpha=0.06)$", r"\toprule", r"\bottomrule",
                r"\texttt{single, joint}", rf"\multicolumn{{8}}{{c}}{{Ensemble {full}}}"):
        assert row in tex
    t2 = pd.read_csv(smoke_run / SMOKE_RESULTS / "tables/table2.csv")
    assert t2.subset.tolist() == SMOKE_SUBSETS
    for metric in ("violation", "success"):
        for col in ("mean", "std", "best", "multiple", "single"):
            assert f"{metric}_{col}" in t2
    # One best member per row, chosen here by hand on the selection stream's raw trials: the highest success
    # among the members whose violation is at most quality.max_violation (0.05; ties: lower violation, then the
    # lower seed), else the lowest violation; and both of its rates on the evaluation trials.
    r = smoke_run / SMOKE_RESULTS

    def rates(kind, seed):
        cell = pd.read_csv(r / f"eval/{kind}/member{seed}/alpha0.06.csv")
        return cell.violated.mean(), cell.success.mean()

    for row in t2.itertuples():
        seeds = range(1, int(row.subset.split("-")[1]) + 1)
        chosen = {s: rates("selection", s) for s in seeds}
        within = [s for s in seeds if chosen[s][0] <= 0.05]
        best = (min(within, key=lambda s: (-chosen[s][1], chosen[s][0], s)) if within
                else min(seeds, key=lambda s: (chosen[s][0], -chosen[s][1], s)))
        assert row.best_member == f"member{best}"
        assert (row.violation_best, row.success_best) == pytest.approx(rates("cells", best), abs=1e-12)
    assert "selection trials disjoint" in (r / "tables/table2.md").read_text()
    md = (smoke_run / SMOKE_RESULTS / "tables/table1.md").read_text()
    assert "(paper)" in md and "[" in md  # paper values beside ours, with intervals


def test_smoke_rates_match_per_trial_outcomes(smoke_run):
    r = smoke_run / SMOKE_RESULTS
    summary = pd.read_csv(r / "eval/summary.csv", keep_default_na=False, na_values=[""])
    for col in ("violation_rate", "success_rate", "violation_low", "violation_high", "safe_fraction"):
        assert summary[col].between(0, 1).all()
    assert (summary.violation_low <= summary.violation_rate).all()
    assert (summary.violation_rate <= summary.violation_high).all()
    for _, row in summary.iterrows():
        if row.controller == "nominal":
            cell = pd.read_csv(r / "eval/cells/nominal.csv")
        else:
            cell = pd.read_csv(r / f"eval/cells/{row.controller}/alpha{row.alpha!r}.csv")
        assert row.trials == len(cell) == 40
        assert row.violations == cell.violated.sum()
        assert row.successes == cell.success.sum()
        assert row.violations + row.successes + row.timeouts == row.trials
        assert math.isclose(row.violation_rate, cell.violated.mean())
    t1 = pd.read_csv(r / "tables/table1.csv")
    s06 = summary[summary.alpha.isna() | (summary.alpha == 0.06)].set_index("controller")
    for _, row in t1.iterrows():
        assert math.isclose(row.violation_rate, s06.loc[row.controller, "violation_rate"])
    cert = pd.read_csv(r / "certify/summary.csv")
    assert set(cert.policy) == ({f"ensemble{SMOKE_FULL}_multiple", f"ensemble{SMOKE_FULL}_multiple_joint"}
                                | {f"member{s}" for s in SMOKE_SEEDS})
    assert ((cert.beta_a == cert.n_cert - cert.k) & (cert.beta_b == cert.k + 1)).all()
    assert (cert.lower_bound <= cert["mean"]).all()


def test_subsets_read_the_evaluate_stages_cells_and_those_equal_a_fresh_run(smoke_run):
    """The subsets stage runs no cell that the evaluate stage has: its rows for those ensembles are the evaluate
    cells' outcomes, and running them afresh here, as the subsets stage would, gives the same trials."""
    from hjcp.artifacts import read_joint_residuals, read_scores
    from hjcp.evaluate.subsets import evaluate_subsets, read_bits
    from hjcp.evaluate.trials import TrialSet
    from hjcp.learn.member import load_member
    from hjcp.safety.modes import joint_calibration
    from hjcp.systems import make_env

    r = smoke_run / SMOKE_RESULTS
    first = (r / "logs/subsets/size2_last2.log").read_text()
    last = (r / f"logs/subsets/size{len(SMOKE_SEEDS)}_last{max(SMOKE_SEEDS)}.log").read_text()
    assert "read 2 cells from the evaluate stage: ensemble1-2_multiple, ensemble1-2_single" in first
    assert f"read 6 cells from the evaluate stage: ensemble{SMOKE_FULL}_multiple," in last
    bits = {"violated_trials": str, "success_trials": str}
    table = pd.concat([pd.read_csv(p, dtype=bits) for p in sorted((r / "subsets").glob("*.csv"))])
    full = tuple(SMOKE_SEEDS)
    reused = [((1, 2), "per_member"), (full, "per_member"), (full, "bonferroni"), (full, "joint")]
    env = make_env({"system": "highway"})
    members = {s: load_member(r / f"members/seed{s}.pt") for s in SMOKE_SEEDS}
    n_cal = SMOKE_CONFIG["calibration"]["n_cal"]
    scores = {s: read_scores(r / f"calibration/seed{s}.csv", n_cal) for s in SMOKE_SEEDS}
    joint = joint_calibration(read_joint_residuals(r / f"calibration/ensemble{SMOKE_FULL}_joint.csv",
                                                   full)["calibration"])
    trials = SMOKE_CONFIG["evaluation"]["trials"]
    x0 = TrialSet.evaluation(0, trials).initial_states(env, "cpu")
    for subset, mode in reused:
        label = "-".join(map(str, (subset[0], subset[-1])))
        fresh = evaluate_subsets(env, members, scores, [subset], 0.06, x0, strategies=["single", "multiple"],
                                 modes=[mode], n_joint=SMOKE_CONFIG["subsets"]["n_joint"], joints={full: joint},
                                 horizon=SMOKE_CONFIG["calibration"]["horizon"])
        for row in fresh.itertuples():
            stored = table[(table.subset == label) & (table["mode"] == mode) & (table.strategy == row.strategy)]
            assert len(stored) == 1
            suffix = "" if mode == "per_member" else f"_{mode}"
            cell = pd.read_csv(r / f"eval/cells/ensemble{label}_{row.strategy}{suffix}/alpha0.06.csv")
            assert stored.violated_trials.item() == row.violated_trials
            assert stored.success_trials.item() == row.success_trials
            assert (read_bits(row.violated_trials) == cell.sort_values("trial").violated.to_numpy()).all()


def test_the_by_hand_chain_reproduces_the_workflows_bytes_end_to_end(smoke_run, tmp_path):
    """`hjcp train -> calibrate -> quantile -> evaluate -> certify`, each reading the one before's file and the
    config as the workflow merges it (config.yaml, then smoke.yaml), writes the workflow's bytes at every step."""
    import subprocess
    import sys

    r = smoke_run / SMOKE_RESULTS

    def hjcp(*args):
        proc = subprocess.run([sys.executable, "-m", "hjcp", *args, "--config", str(smoke_run / "config.yaml"),
                               str(smoke_run / "smoke.yaml")], capture_output=True, text=True, cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr

    def same(ours, theirs):
        assert (tmp_path / ours).read_bytes() == (r / theirs).read_bytes(), ours

    hjcp("train", "--seed", "2", "--out", str(tmp_path / "seed2.pt"))
    same("seed2.pt", "members/seed2.pt")
    same("seed2.train.csv", "members/seed2.train.csv")
    hjcp("calibrate", "--member", str(tmp_path / "seed2.pt"), "--seed", "2", "--out", str(tmp_path / "cal.csv"))
    same("cal.csv", "calibration/seed2.csv")
    for alpha in SMOKE_ALPHAS:
        hjcp("quantile", "--calibration", str(tmp_path / "cal.csv"), "--seed", "2", "--alpha", str(alpha),
             "--out", str(tmp_path / f"q{alpha}.json"))
        same(f"q{alpha}.json", f"quantiles/seed2/alpha{alpha}.json")
    policy = ["--members", str(tmp_path / "seed2.pt"), "--quantiles", str(tmp_path / "q0.06.json"),
              "--alpha", "0.06", "--controller", "member2"]
    hjcp("evaluate", *policy, "--out", str(tmp_path / "cell.csv"))
    same("cell.csv", "eval/cells/member2/alpha0.06.csv")
    hjcp("certify", *policy, "--out", str(tmp_path / "cert.csv"))
    same("cert.csv", "certify/member2_alpha0.06.csv")
    # an ensemble from the workflow's own members and quantiles
    policy = ["--members", str(r / "members/seed1.pt"), str(r / "members/seed2.pt"),
              "--quantiles", str(r / "quantiles/seed1/alpha0.06.json"), str(r / "quantiles/seed2/alpha0.06.json"),
              "--alpha", "0.06", "--controller", "ensemble1-2_single"]
    hjcp("evaluate", *policy, "--out", str(tmp_path / "ensemble.csv"))
    same("ensemble.csv", "eval/cells/ensemble1-2_single/alpha0.06.csv")


def test_slurm_profile_dry_run_bundles_cells_and_keeps_trivial_rules_local(fresh):
    pytest.importorskip("snakemake_executor_plugin_slurm", reason="the slurm executor plugin is not installed")
    out = snakemake("-n", "--profile", "profiles/slurm", "all", cwd=fresh).stdout
    assert "Job stats:" in out and out.count("\nrule train:") == 5
    jobs = Counter(j.rule for j in Plan(workflow_config()).jobs("all"))
    cells = jobs["evaluate_selection"] + jobs["evaluate_nominal"]  # single cells; an evaluate job goes alone
    assert out.count("Group job cells") == math.ceil(cells / 20)  # 20 cells to one cluster job
    lint = snakemake("--lint", cwd=fresh)
    assert "Congratulations" in lint.stdout + lint.stderr


def test_every_rule_the_slurm_profile_names_exists():
    """Against the registry, which tests/pipeline/test_plan.py holds equal to the Snakefile's rules."""
    from hjcp.pipeline.rules import RULES

    profile = yaml.safe_load((ROOT / "profiles/slurm/config.yaml").read_text())
    named = set(profile["groups"]) | set(profile["set-threads"]) | set(profile["set-resources"])
    assert named and named - set(RULES) == set()


@pytest.fixture(scope="module")
def smoke_report(smoke_run):
    path = smoke_run / SMOKE_RESULTS / "report.html"
    snakemake("--report", str(path.relative_to(smoke_run)), "--configfile", "smoke.yaml", cwd=smoke_run)
    return path


def test_report_registers_every_figure_once_and_every_table(smoke_report):
    text = smoke_report.read_text()
    registered = re.findall(r'"name": "([^"]+)", "filename": "[^"]+"', text)
    figures = ["fig2_robustness", "fig3a_strategies", "fig3b_certificate", "fig4_env", "value_slice", "member_curves",
               "coverage_validity", "subsets"]
    figures += [f"member{s}_{k}" for s in SMOKE_SEEDS for k in ("training", "scores")]
    assert sorted(n for n in registered if n.endswith((".png", ".pdf"))) == sorted(f"{f}.png" for f in figures)
    for table in ("table1", "table2"):
        assert {f"{table}.{ext}" for ext in ("csv", "md", "tex")} <= set(registered)
    assert {"risk.csv", "risk.md", "subsets.csv", "subsets.md"} <= set(registered)
    assert {"summary.csv"} <= set(registered)
    assert "data:image/png;charset=utf8;filename=fig2_robustness.png;base64," in text  # embedded, not linked
    # The figures that one generic rule draws carry their own captions (workflow/rules/figures.smk).
    for words in ("the paper&#39;s Figure 2", "the paper&#39;s radar form", "the quality bar&#39;s violation bound"):
        assert words in text or words.replace("&#39;", "'") in text, words


def test_report_renders_in_a_headless_browser(smoke_report, tmp_path):
    from hjcp.report import browser

    if browser.find_browser() is None:
        pytest.skip("no headless chromium here: `make test` installs Debian's where it runs as root with apt-get; "
                    "the report's content is checked by test_report_registers_every_figure_once_and_every_table")
    dom = browser.rendered_dom(smoke_report)
    for word in ("Figures", "Tables", "fig2_robustness.png", "table1.md"):
        assert word in dom, word


def test_an_ensemble_in_another_mode_reads_its_own_quantiles_and_the_cli_agrees(smoke_run, tmp_path):
    """The workflow's joint-mode cell: its quantiles are the joint calibration of the ensemble's own residuals,
    and `hjcp evaluate` on that one quantile file gives the same bytes."""
    import json
    import subprocess
    import sys

    from hjcp.safety.modes import joint_calibration

    r = smoke_run / SMOKE_RESULTS
    full, seeds = SMOKE_FULL, SMOKE_SEEDS
    residuals = pd.read_csv(r / f"calibration/ensemble{full}_joint.csv")
    calibration = residuals[residuals.split == "calibration"][[f"r{s}" for s in seeds]].to_numpy()
    stored = json.loads((r / f"quantiles/ensemble{full}_joint/alpha0.06.json").read_text())
    expected = joint_calibration(calibration).quantiles(0.06)
    assert [stored["q_hat"][str(s)] for s in seeds] == pytest.approx(expected, rel=1e-12)
    cell_path = r / f"eval/cells/ensemble{full}_multiple_joint/alpha0.06.csv"
    cell = pd.read_csv(cell_path)
    assert set(cell.controller) == {f"ensemble{full}_multiple_joint"} and set(cell.strategy) == {"multiple"}

    members = [str(r / f"members/seed{s}.pt") for s in seeds]
    args = [sys.executable, "-m", "hjcp", "evaluate", "--controller", f"ensemble{full}_multiple_joint", "--members",
            *members, "--quantiles", str(r / f"quantiles/ensemble{full}_joint/alpha0.06.json"), "--alpha", "0.06",
            "--config", str(smoke_run / "smoke.yaml"), "--out", str(tmp_path / "cell.csv")]
    proc = subprocess.run(args, capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "cell.csv").read_bytes() == cell_path.read_bytes()
    # The member quantile files in its place are refused, naming the count it needs.
    args[args.index("--quantiles") + 1] = str(r / f"quantiles/seed{seeds[0]}/alpha0.06.json")
    args[args.index("--quantiles") + 1:args.index("--quantiles") + 1] = [str(r / f"quantiles/seed{s}/alpha0.06.json")
                                                                           for s in seeds[1:]]
    proc = subprocess.run(args, capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode != 0 and "1 quantile file(s)" in proc.stderr


def test_the_snakefile_and_rule_files_are_as_snakefmt_writes_them():
    """`snakefmt --check` (its settings in pyproject.toml): the workflow files keep one layout."""
    import subprocess
    import sys

    pytest.importorskip("snakefmt", reason="snakefmt comes with the test extra: pip install -e '.[test]'")
    proc = subprocess.run([sys.executable, "-m", "snakefmt", "--check", "Snakefile", "workflow/rules"], cwd=ROOT,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
