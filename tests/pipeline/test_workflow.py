"""The Snakemake workflow: lint, planned jobs, config validation, and a real smoke run of the whole DAG."""

import math
import re
from collections import Counter

import pandas as pd
import pytest
import yaml

from conftest import (ROOT, SMOKE, SMOKE_ALPHAS, SMOKE_CONFIG, SMOKE_FULL, SMOKE_RESULTS,
                      SMOKE_SEEDS, SMOKE_SUBSETS, copy_workflow, snakemake)
from hjcp.artifacts import cell_identity


def planned(*args, cwd=ROOT) -> Counter:
    """Job counts of a dry run, read from its 'Job stats' block."""
    out = snakemake("-n", *args, cwd=cwd).stdout
    block = out[out.index("Job stats:"):]
    counts = Counter()
    for line in block.splitlines()[3:]:
        parts = line.split()
        if len(parts) != 2 or parts[0] == "total":
            break
        counts[parts[0]] = int(parts[1])
    return counts


def planned_outputs(*args, cwd=ROOT) -> list[str]:
    out = snakemake("-n", *args, cwd=cwd).stdout
    return [path for line in re.findall(r"^    output: (.+)$", out, flags=re.M) for path in line.split(", ")]


@pytest.mark.slow
def test_lint_passes():
    proc = snakemake("--lint")
    assert "Congratulations" in proc.stdout + proc.stderr


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    return copy_workflow(tmp_path_factory.mktemp("fresh"))


def test_default_dry_run_job_counts(fresh):
    config = yaml.safe_load((ROOT / "config.yaml").read_text())
    n_seeds, n_alphas = len(config["seeds"]), len(config["alphas"])
    n_strategies, n_modes = len(config["evaluation"]["strategies"]), len(config["evaluation"]["modes"])
    # every subset in the paper's mode, and the full ensemble in each other mode, under each strategy
    n_ensembles = (len(config["evaluation"]["subsets"]) + n_modes - 1) * n_strategies
    counts = planned("all", cwd=fresh)
    assert counts["train"] == 5 and counts["calibrate"] == 5
    assert counts["quantile"] == n_seeds * n_alphas
    assert counts["ensemble_quantiles"] == (n_modes - 1) * n_alphas  # the full ensemble, per mode and alpha
    assert counts["evaluate"] == n_seeds + n_ensembles  # one job per controller, writing its cell at every alpha
    assert counts["evaluate_nominal"] == 1  # pi_nom does not depend on alpha
    assert counts["certify"] == 3 + n_seeds  # the 1-5 ensemble in each of three modes, and each member
    assert counts["joint_residuals"] == 1  # the joint mode's calibration set, of the full ensemble only
    # one subsets job per size k and highest seed, which can be any of the n - k + 1 highest seeds
    assert counts["subset_cells"] == sum(n_seeds - k + 1 for k in range(2, n_seeds + 1))


def test_the_deployment_and_draws_targets_plan_their_own_jobs(fresh):
    config = yaml.safe_load((ROOT / "config.yaml").read_text())
    n_seeds, n_modes = len(config["seeds"]), len(config["deployment"]["modes"])
    counts = planned("deployment", cwd=fresh)
    # each member and the full ensemble per rollout mode, one job for every alpha; their cells, one audit
    assert counts["closed_loop_quantiles"] == (n_seeds + 1) * n_modes
    assert counts["deployment_audit"] == 1 and counts["deployment_table"] == 1
    assert counts["evaluate"] >= n_modes * (n_seeds + 2)  # the members, and the ensemble under each strategy
    draws = planned("draws", cwd=fresh)
    pool = len(config.get("draws", {}).get("pool", range(1, 11)))
    assert draws["train"] == pool and draws["draw_cells"] == 6  # 30 draws, 5 a job
    assert "deployment_audit" not in draws and "draw_cells" not in planned("all", cwd=fresh)


def test_members_train_in_seed_order_before_anything_else(fresh):
    out = snakemake("-n", "all", cwd=fresh).stdout
    priority = {}
    for rule, block in re.findall(r"^rule (\w+):\n((?:    .*\n)+)", out, flags=re.M):
        found = re.search(r"^    priority: (\d+)$", block, flags=re.M)
        if rule == "train":
            priority[int(re.search(r"wildcards: seed=(\d+)", block).group(1))] = int(found.group(1))
        elif found:
            assert rule == "calibrate" and int(found.group(1)) == 1, block
    seeds = sorted(priority)
    assert seeds == [1, 2, 3, 4, 5]
    assert [priority[s] for s in seeds] == sorted(priority.values(), reverse=True)  # seed 1 first
    assert len(set(priority.values())) == 5 and min(priority.values()) > 1  # each above calibrate's 1


def test_the_second_system_plans_its_known_answer_and_no_highway_scene(fresh):
    counts = planned("all", "--configfile", "configs/double_integrator.yaml", cwd=fresh)
    assert counts["known_answer"] == 1 and counts["train"] == 3
    assert "fig4_env" not in counts and "value_slice" not in counts  # they draw highway scenes
    assert counts["table1"] == counts["table2"] == 1


def test_a_registered_strategy_named_in_the_config_gets_its_controllers(fresh, tmp_path):
    # committed is in the registry but not in the default config: naming it is all a user does
    path = tmp_path / "committed.yaml"
    path.write_text(yaml.safe_dump({"evaluation": {"strategies": ["multiple", "committed"]}}))
    outputs = planned_outputs("all", "--configfile", str(path), cwd=fresh)
    evaluated = {m.group(1) for p in outputs if (m := re.search(r"/eval/cells/(ensemble[^/]+)/", p))}
    config = yaml.safe_load((ROOT / "config.yaml").read_text())
    expected = {f"ensemble{sub}_{st}" for sub in config["evaluation"]["subsets"] for st in ("multiple", "committed")}
    expected |= {f"ensemble1-5_{st}_{mode}" for st in ("multiple", "committed") for mode in ("bonferroni", "joint")}
    assert evaluated == expected


def test_single_table_target_plans_only_what_table1_needs(fresh):
    counts = planned("results/tables/table1.md", cwd=fresh)
    assert set(counts) == {"train", "calibrate", "quantile", "ensemble_quantiles", "joint_residuals", "evaluate",
                           "evaluate_nominal", "table1"}
    # A controller's evaluate job writes its cells at every alpha, so it needs every alpha's quantiles.
    alphas = yaml.safe_load((ROOT / "config.yaml").read_text())["alphas"]
    assert counts["quantile"] == 5 * len(alphas)
    assert counts["ensemble_quantiles"] == 2 * len(alphas)  # bonferroni and joint
    assert counts["evaluate"] == 11  # five members, and the ensemble under both strategies in three modes
    outputs = planned_outputs("results/tables/table1.md", cwd=fresh)
    cells = [cell_identity(o) for o in outputs if "/eval/cells/" in o and "nominal" not in o]
    controllers = {c for c, _ in cells}
    assert len(controllers) == 11 and sorted(cells) == sorted((c, float(a)) for c in controllers for a in alphas)
    assert not any("/figures/" in o for o in outputs)


# Configs that must stop before any job, and what the message must name. The CLI
# (hjcp.pipeline.config_checks.validate_config) and the Snakefile run the same checks (hjcp.pipeline.config_checks.config_problems),
# so both refuse each one alike.
BAD_CONFIGS = [
    ({"alphas": [0.06, 1.5]}, ["alphas", "exclusiveMaximum"]),
    ({"train": {"learning_rate": 1e-3}}, ["train.learning_rate: no such key in train; the nearest are"]),
    ({"alhpas": [0.06]}, ["alhpas: no such key in the config; the nearest are alphas"]),
    ({"evaluation": {"trails": 100}}, ["evaluation.trails: no such key in evaluation; the nearest are trials"]),
    ({"recipes": {"highway": {"totl_updates": 5}}},
     ["recipes.highway.totl_updates: no such key in recipes.highway; the nearest are total_updates"]),
    ({"evaluation": {"trials": "many"}}, ["trials", "type"]),
    ({"env": {"oncoming": "rear"}}, ["oncoming", "enum"]),
    ({"seeds": []}, ["seeds", "minItems"]),
    ({"tables": {"alpha": 0.05}}, ["tables.alpha", "not in alphas"]),
    ({"evaluation": {"subsets": ["1-7"]}}, ["subsets", "1-7", "not in seeds"]),
    ({"evaluation": {"strategies": ["majority"]}}, ["evaluation.strategies", "unknown strategy 'majority'"]),
    ({"evaluation": {"modes": ["per_member", "median"]}}, ["evaluation.modes", "unknown calibration mode 'median'"]),
    ({"evaluation": {"modes": ["joint"]}}, ["evaluation.modes", "keep the paper's mode 'per_member'"]),
    ({"certify": {"policies": ["ensemble1-5_multiple_median"]}}, ["certify.policies", "multiple_median"]),
    ({"deployment": {"modes": ["joint"]}}, ["deployment.modes", "'joint' is not a mode calibrated by rollouts"]),
    ({"deployment": {"delta": 1.5}}, ["['deployment']['delta']", "maximum"]),
    ({"draws": {"modes": ["median"]}}, ["draws.modes", "unknown calibration mode 'median'"]),
    ({"draws": {"pool": [1, 2, 3], "size": 4}}, ["draws.size = 4", "pool of 3"]),
    ({"subsets": {"margins": {"violation": -0.1}}}, ["violation", "minimum"]),
    ({"env": {"system": "double_integrator", "oncoming": "front"}}, ["oncoming", "not options of system"]),
    ({"env": {"system": "pendulum"}}, ["env.system", "unknown system 'pendulum'"]),
    ({"env": {"horizon": 0}}, ["env.horizon", "minimum"]),
    ({"recipes": {"pendulum": {}}}, ["recipes", "['pendulum'] are no systems"]),
    # config.yaml's recipe is the highway's: switching the system alone must not train on it
    ({"env": {"system": "double_integrator"}}, ["recipes", "no training recipe for system 'double_integrator'"]),
    ({"env": {"system": "double_integrator"}, "recipes": {"double_integrator": {"progress_weight": 0.1}}},
     ["train.progress_weight", "progress(x, u)", "'double_integrator' has none"]),
]


@pytest.mark.parametrize("override, names", BAD_CONFIGS)
def test_bad_config_stops_before_any_job_and_names_key_and_rule(fresh, tmp_path, override, names):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(override))
    proc = snakemake("-n", "all", "--configfile", str(path), cwd=fresh, check=False)
    message = proc.stdout + proc.stderr
    assert proc.returncode != 0
    assert "Job stats" not in message
    for name in names:
        assert name in message, message[-3000:]


@pytest.mark.parametrize("override, names", BAD_CONFIGS)
@pytest.mark.parametrize("over_the_defaults", [True, False], ids=["over config.yaml", "alone"])
def test_the_cli_refuses_what_the_snakefile_refuses(override, names, over_the_defaults, tmp_path, capsys):
    """`hjcp train --config` reads one file: the override written over config.yaml, as the Snakefile merges it,
    or the override alone, with the schema's defaults. Either way it stops before training, naming the key."""
    from snakemake.utils import update_config

    from hjcp.pipeline.cli import main

    config = yaml.safe_load((ROOT / "config.yaml").read_text()) if over_the_defaults else {}
    update_config(config, override)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(config))
    assert main(["train", "--seed", "1", "--config", str(path), "--out", str(tmp_path / "seed1.pt")]) == 2
    message = " ".join(capsys.readouterr().err.split())
    for name in names:
        assert name in message, message
    assert not (tmp_path / "seed1.pt").exists()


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
    # Every member, and the full ensemble in each mode and strategy, at every alpha of the smoke config.
    n = len(SMOKE_SEEDS)
    assert len(audit) == len(SMOKE_ALPHAS) * (n + 3 * 2) and set(audit["mode"]) == {"per_member", "bonferroni", "joint"}
    subsets = pd.read_csv(r / "tables/subsets.csv")
    n_subsets = 2 ** n - n - 1  # every subset of two or more members
    assert len(subsets) == n_subsets * 3 * 2 and subsets.subset.nunique() == n_subsets  # every mode and strategy
    risk = pd.read_csv(r / "tables/risk.csv")
    assert len(risk) == n + 2 * 3
    # the deployment target: every member and the ensemble in each rollout mode beside the paper's mode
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
    assert not list(r.rglob("*.tmp"))  # nothing half-written left behind


def test_smoke_tables_have_the_papers_rows_and_columns(smoke_run):
    t1 = pd.read_csv(smoke_run / SMOKE_RESULTS / "tables/table1.csv")
    full = SMOKE_FULL
    modes = [f"ensemble{full}_multiple", f"ensemble{full}_single"] + [
        f"ensemble{full}_{st}_{mode}" for mode in ("bonferroni", "joint") for st in ("multiple", "single")]
    assert t1.controller.tolist() == [f"member{s}" for s in SMOKE_SEEDS] + modes + ["nominal"]
    # The paper's numbers belong to its five members (tests/report/test_tables.py); beside these, pi_nom's only.
    assert t1.paper_violation.iloc[:-1].isna().all() and t1.paper_violation.iloc[-1] == 0.46
    tex = (smoke_run / SMOKE_RESULTS / "tables/table1.tex").read_text()
    for row in ("Violation", "Success", r"$\hat{q}(\alpha=0.06)$", r"\toprule", r"\bottomrule",
                r"\texttt{single, joint}", rf"\multicolumn{{6}}{{c}}{{Ensemble {full}}}"):
        assert row in tex
    t2 = pd.read_csv(smoke_run / SMOKE_RESULTS / "tables/table2.csv")
    assert t2.subset.tolist() == SMOKE_SUBSETS
    for metric in ("violation", "success"):
        for col in ("mean", "std", "best", "multiple", "single"):
            assert f"{metric}_{col}" in t2
    # one best member per row, chosen on the selection stream, with both of its evaluation rates
    from hjcp.evaluate.cells import summarize
    from hjcp.artifacts import read_cells
    from hjcp.evaluate.quality import best_member

    r = smoke_run / SMOKE_RESULTS
    evaluation = summarize(read_cells(sorted((r / "eval/cells").glob("member*/alpha0.06.csv")))).set_index("controller")
    selection = summarize(read_cells(sorted((r / "eval/selection").glob("member*/alpha0.06.csv"))))
    for row in t2.itertuples():
        names = [f"member{s}" for s in range(1, int(row.subset.split("-")[1]) + 1)]
        assert row.best_member == best_member(selection.set_index("controller").loc[names].reset_index())
        assert row.violation_best == evaluation.loc[row.best_member, "violation_rate"]
        assert row.success_best == evaluation.loc[row.best_member, "success_rate"]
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


def test_changing_alphas_or_subsets_reruns_only_affected_jobs(smoke_run):
    config = yaml.safe_load((smoke_run / "smoke.yaml").read_text())
    config["alphas"] = [0.06, 0.2, 0.1]
    (smoke_run / "more_alphas.yaml").write_text(yaml.safe_dump(config))
    # The smoke recipe chooses checkpoints on the alpha curve (select_by: curve) at its own eval_alphas, so a
    # new alpha on the grid retrains no member; a grid-wide validation (eval_alphas: null) retrains every one,
    # and so does a new quality.max_violation.
    counts = planned("all", "--configfile", "more_alphas.yaml", cwd=smoke_run)
    assert "train" not in counts and counts["quantile"] == len(SMOKE_SEEDS)
    config["train"]["eval_alphas"] = None
    (smoke_run / "grid_validation.yaml").write_text(yaml.safe_dump(config))
    assert planned("all", "--configfile", "grid_validation.yaml", cwd=smoke_run)["train"] == len(SMOKE_SEEDS)
    config = yaml.safe_load((smoke_run / "smoke.yaml").read_text())
    config.setdefault("quality", {})["max_violation"] = 0.1
    (smoke_run / "looser.yaml").write_text(yaml.safe_dump(config))
    assert planned("all", "--configfile", "looser.yaml", cwd=smoke_run)["train"] == len(SMOKE_SEEDS)

    config = yaml.safe_load((smoke_run / "smoke.yaml").read_text())
    config["evaluation"]["subsets"] = SMOKE_SUBSETS + ["2+3"]
    (smoke_run / "more_subsets.yaml").write_text(yaml.safe_dump(config))
    counts = planned("all", "--configfile", "more_subsets.yaml", cwd=smoke_run)
    assert set(counts) <= {"evaluate", "eval_summary", "table2", "subset_cells", "subsets_table", "results_page",
                           "all"}
    assert counts["evaluate"] == 2  # the new subset under each strategy, one job each for every alpha
    # the one subsets job that holds 2+3 now reads its evaluate cells instead of running them
    assert counts["subset_cells"] == 1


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
    assert "Job stats:" in out
    counts = planned("--profile", "profiles/slurm", "all", cwd=fresh)
    assert counts["train"] == 5
    cells = counts["evaluate_selection"] + counts["evaluate_nominal"]  # single cells; an evaluate job goes alone
    assert out.count("Group job cells") == math.ceil(cells / 20)  # 20 cells to one cluster job
    lint = snakemake("--lint", cwd=fresh)
    assert "Congratulations" in lint.stdout + lint.stderr


def test_every_rule_the_slurm_profile_names_exists(fresh):
    profile = yaml.safe_load((ROOT / "profiles/slurm/config.yaml").read_text())
    named = set(profile["groups"]) | set(profile["set-threads"]) | set(profile["set-resources"])
    listing = snakemake("--list-rules", cwd=fresh).stdout.splitlines()
    rules = {line.split()[0] for line in listing if line and not line[0].isspace()}  # "name (docstring)"
    assert named - rules == set()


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
