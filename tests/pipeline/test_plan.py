"""The workflow's plan as library code (hjcp.pipeline.plan): which jobs each config runs and what each reads and
writes, in milliseconds; tests/pipeline/test_workflow.py checks with one dry run per config that the Snakefile
plans exactly these jobs."""

import re
from collections import Counter
from math import comb

import pytest
import yaml

from conftest import ROOT, workflow_config
from hjcp.core.layout import TEMPLATES, Layout, parse_path
from hjcp.core.schema import ConfigError
from hjcp.evaluate.names import ControllerSpec, controller_name, owner_name, parse_controller, parse_subset
from hjcp.pipeline.plan import Plan
from hjcp.pipeline.rules import RULES, producer

CONFIGS = {"default": (), "smoke": ("tests/smoke.yaml",), "double integrator": ("configs/double_integrator.yaml",),
           "ten seeds": ("configs/double_integrator.yaml", "configs/double_integrator_ten_seeds.yaml")}
TARGETS = ("all", "deployment", "draws", "adaptive")


@pytest.fixture(scope="module", params=list(CONFIGS))
def plan(request):
    return Plan(workflow_config(*CONFIGS[request.param]))


def counts(jobs) -> Counter:
    return Counter(job.rule for job in jobs)


def test_every_path_of_every_job_is_a_layout_path_that_round_trips(plan):
    """Each file a job reads or writes parses back to its kind and fields, and those fields format the same
    path: one table of names, read both ways; and its writer is the job that lists it as an output."""
    jobs = plan.jobs(*TARGETS)
    writers = {path: job for job in jobs for path in job.outputs}
    for job in jobs:
        for path in job.inputs + job.outputs:
            if not path.startswith(plan.layout.root + "/"):  # the page's template, the reference run's tables
                assert path == "src/hjcp/templates/results.html.j2" or (
                    plan.reference and path.startswith(plan.reference + "/") and job.rule == "compare_reference"), path
                continue
            found = plan.layout.parse(path)
            assert plan.layout.path(found.kind, **found.fields) == path
            assert parse_path(path) == found  # read from its end alone, the same
            rule, wildcards = producer(plan, path)
            assert (rule, wildcards) == (writers[path].rule, writers[path].wildcards), path


def test_the_plans_of_the_configs_write_every_kind_of_file_of_the_layout():
    written = {parse_path(p).kind for overlays in CONFIGS.values()
               for job in Plan(workflow_config(*overlays)).jobs(*TARGETS) for p in job.outputs}
    assert written == set(TEMPLATES) - {"log", "benchmark", "run_log", "run_benchmark"}


def test_a_path_of_no_known_kind_is_refused_and_a_field_keeps_its_type():
    layout = Layout("results")
    with pytest.raises(ValueError, match="not a results file of any known kind"):
        layout.parse("results/members/seed1.pth")
    with pytest.raises(ValueError, match="not under the results folder"):
        layout.parse("elsewhere/members/seed1.pt")
    assert layout.parse(layout.quantile(3, 0.001)).fields == {"seed": 3, "alpha": 0.001}
    assert layout.parse("results/quantiles/member3_closed_loop/alpha1e-05.json").fields == {
        "owner": "member3_closed_loop", "alpha": 1e-05}
    assert layout.member("{seed}") == "results/members/seed{seed}.pt"  # a wildcard stays a pattern


def test_a_jobs_files_are_grouped_by_the_alpha_and_the_owner_their_names_give():
    from hjcp.core.layout import by_alpha, one_by_alpha, same_alphas

    layout = Layout("r")
    quantiles = [layout.quantile(s, a) for a in (0.06, 0.2) for s in (1, 2)]
    assert by_alpha(quantiles) == {0.06: quantiles[:2], 0.2: quantiles[2:]}  # in the order declared
    cells = [layout.cell(c, a) for c in ("member1", "ensemble1-2_single") for a in (0.2, 0.06)]
    assert by_alpha(cells, "controller") == {0.2: {"member1": cells[0], "ensemble1-2_single": cells[2]},
                                             0.06: {"member1": cells[1], "ensemble1-2_single": cells[3]}}
    assert one_by_alpha(cells[:2]) == {0.2: cells[0], 0.06: cells[1]}
    with pytest.raises(ValueError, match="one file per alpha expected"):
        one_by_alpha(cells)
    with pytest.raises(ValueError, match="a second file of member1 at alpha 0.2"):
        by_alpha([cells[0], cells[0]], "controller")
    with pytest.raises(ValueError, match="names no alpha"):
        by_alpha([layout.member(1)])
    assert same_alphas("job", a={0.2: 1, 0.06: 2}, b={0.06: 3, 0.2: 4}, c=None) == [0.2, 0.06]
    with pytest.raises(ValueError, match=r"job: b covers alphas \[0.06\] but a covers \[0.06, 0.2\]"):
        same_alphas("job", a={0.2: 1, 0.06: 2}, b={0.06: 3})


def planned_controllers(plan) -> set[str]:
    jobs = plan.jobs(*TARGETS)
    found = {dict(j.wildcards)["controller"] for j in jobs if "controller" in dict(j.wildcards)}
    return found | set(plan.cert_policies) | set(plan.risk_policies) | set(plan.deploy_policies) | {
        c for figure in plan.cell_figures().values() for c in figure["read"]}


def test_every_planned_controller_name_round_trips_through_the_one_formatter(plan):
    names = planned_controllers(plan)
    assert len(names) > 10
    for name in names:
        spec = parse_controller(name)
        assert controller_name(spec.kind, spec.members, spec.strategy, spec.mode) == name == spec.name
        assert ControllerSpec(spec.kind, spec.members, spec.strategy, spec.mode) == spec


def test_the_formatter_refuses_what_no_controller_is():
    with pytest.raises(ValueError, match="one seed"):
        controller_name("member", (1, 2))
    with pytest.raises(ValueError, match="names its strategy"):
        controller_name("ensemble", (1, 2))
    with pytest.raises(ValueError, match="expected 'nominal', 'member' or 'ensemble'"):
        controller_name("committee", (1,))


def test_no_controller_name_is_assembled_outside_the_formatter():
    """Controller names are written by hjcp.evaluate.names alone: no f-string or concatenation elsewhere in the
    library or the workflow spells one (a figure's or a title's own text is no controller name)."""
    spelled = re.compile(r"""f["'](member|ensemble)\{|["'](member|ensemble)["']\s*\+|rf["'](member|ensemble)\\?\{""")
    found = []
    for path in sorted([*(ROOT / "src/hjcp").rglob("*.py"), *(ROOT / "workflow").rglob("*.smk"), ROOT / "Snakefile",
                        *(ROOT / "workflow/scripts").glob("*.py")]):
        if path.name == "names.py":
            continue
        for number, line in enumerate(path.read_text().splitlines(), 1):
            if spelled.search(line):
                found.append(f"{path.relative_to(ROOT)}:{number}: {line.strip()}")
    assert found == []


def test_the_default_config_plans_the_papers_jobs():
    config = workflow_config()
    plan = Plan(config)
    n_seeds, n_alphas = len(config["seeds"]), len(config["alphas"])
    n_strategies, n_modes = len(config["evaluation"]["strategies"]), len(config["evaluation"]["modes"])
    assert config["evaluation"]["modes"] == ["per_member", "bonferroni", "joint", "closed_loop_tested"]
    jobs = counts(plan.jobs("all"))
    # every subset in the paper's mode, and the full ensemble in each other mode, under each strategy
    n_ensembles = (len(config["evaluation"]["subsets"]) + n_modes - 1) * n_strategies
    assert jobs["train"] == jobs["calibrate"] == n_seeds == 5
    assert jobs["quantile"] == n_seeds * n_alphas
    assert jobs["ensemble_quantiles"] == 2 * n_alphas  # the full ensemble, per mode from scores and alpha
    # closed_loop_tested: each member and the full ensemble, one job for its alphas (tables' and certify's)
    assert jobs["closed_loop_quantiles"] == n_seeds + 1 and "closed_loop_quantiles_grid" not in jobs
    assert plan.rollout_alphas == ["0.06"] and len(plan.grid_alphas) == n_alphas - 1
    # one job per controller, writing its cell at every alpha: members in the paper's mode and the ensembles;
    # in closed_loop_tested (members and the full ensemble under each strategy), at its alphas
    assert jobs["evaluate"] == n_seeds + n_ensembles - n_strategies
    assert jobs["evaluate_rollout"] == n_seeds + n_strategies and "evaluate_rollout_grid" not in jobs
    assert jobs["evaluate_nominal"] == 1  # pi_nom does not depend on alpha
    assert jobs["certify"] == 4 + n_seeds  # the 1-5 ensemble in each of four modes, and each member
    assert jobs["joint_residuals"] == 1  # the joint mode's calibration set, of the full ensemble only
    # one subsets job per size k and highest seed, which can be any of the n - k + 1 highest seeds
    assert jobs["subset_cells"] == sum(n_seeds - k + 1 for k in range(2, n_seeds + 1))
    assert jobs["cell_figure"] == 3 and jobs["member_figures"] == n_seeds and jobs["results_page"] == 1
    # the primary family: its plan, every member and the full ensemble in each of 8 configurations on its own
    # stream, and its table
    assert jobs["primary_plan"] == jobs["primary_table"] == 1 and jobs["evaluate_primary"] == n_seeds + 8
    assert plan.primary_configurations == plan.configurations and len(plan.configurations) == 8
    assert jobs["findings"] == jobs["compare_reference"] == 1  # the run's findings, and it against the reference
    assert sum(jobs.values()) == 202 and "draw_cells" not in jobs and "deployment_audit" not in jobs


def test_the_deployment_and_draws_targets_plan_their_own_jobs():
    config = workflow_config()
    plan = Plan(config)
    n_seeds, n_modes = len(config["seeds"]), len(config["deployment"]["modes"])
    deployment = counts(plan.jobs("deployment"))
    # each member and the full ensemble per rollout mode, one job for `all`'s alphas and one for the rest of the
    # grid; their cells likewise, one audit
    assert deployment["closed_loop_quantiles"] == deployment["closed_loop_quantiles_grid"] == (n_seeds + 1) * n_modes
    assert deployment["deployment_audit"] == deployment["deployment_table"] == 1
    assert deployment["evaluate"] == n_seeds + 2 * 3  # the coverage audit's policies in the modes from scores
    assert deployment["evaluate_rollout"] == deployment["evaluate_rollout_grid"] == n_modes * (n_seeds + 2)
    assert plan.deploy_modes == ["closed_loop", "closed_loop_tested"]
    draws = counts(plan.jobs("draws"))
    assert draws["train"] == len(config["draws"]["pool"]) == 10
    assert draws["draw_cells"] == 6 and plan.draw_jobs[0] == plan.draws[:5]  # 30 draws, 5 a job, in order
    assert len(set(plan.draws)) == 30 and all(len(d) == 5 for d in plan.draws)
    assert "deployment_audit" not in draws


def test_the_adaptive_target_plans_one_sequence_per_distribution_against_the_fixed_modes():
    plan = Plan(workflow_config())
    jobs = counts(plan.jobs("adaptive"))
    assert jobs["adaptive_run"] == 3 and jobs["adaptive_table"] == 1  # none, hard_start, lateral
    assert plan.adaptive_shifts == ["none", "hard_start", "lateral"]
    assert plan.adaptive_shift("lateral") == {"env": {"oncoming": "lateral"}} and plan.adaptive_shift("none") == {}
    inputs = plan.inputs("adaptive_run", shift="lateral")
    owners = [owner_name("member", (s,), "closed_loop_tested") for s in range(1, 6)]
    assert inputs["tested"] == [plan.layout.owner_quantile(o, "0.06")
                                for o in owners + [owner_name("ensemble", range(1, 6), "closed_loop_tested")]]
    assert inputs["quantiles"] == [plan.layout.quantile(s, "0.06") for s in range(1, 6)]
    assert inputs["joint"] == [plan.layout.joint_residuals("1-5")]
    # it needs no evaluation cell, audit or table of `all`: only members, their calibration and the quantiles
    assert set(jobs) == {"train", "calibrate", "quantile", "joint_residuals", "closed_loop_quantiles",
                         "adaptive_run", "adaptive_table", "adaptive"}
    assert "adaptive_run" not in counts(plan.jobs("all"))
    with pytest.raises(ValueError, match="no distribution 'sideways'"):
        plan.adaptive_shift("sideways")


def test_a_system_without_shifts_runs_the_training_distribution_only():
    plan = Plan(workflow_config("configs/double_integrator.yaml"))
    assert plan.adaptive_shifts == ["none"] and counts(plan.jobs("adaptive"))["adaptive_run"] == 1


def test_members_train_in_seed_order_before_anything_else():
    plan = Plan(workflow_config())
    priorities = [plan.train_priority(s) for s in plan.seeds]
    assert priorities == sorted(priorities, reverse=True) and len(set(priorities)) == 5 and min(priorities) > 1
    assert plan.train_priority(9) == 2  # a draws pool's extra seed: after the run's own members


def test_the_second_system_plans_its_known_answer_and_no_highway_scene():
    plan = Plan(workflow_config("configs/double_integrator.yaml"))
    jobs = counts(plan.jobs("all"))
    assert jobs["known_answer"] == 1 and jobs["train"] == 3
    assert "fig4_env" not in jobs and "value_slice" not in jobs  # they draw highway scenes
    assert jobs["table1"] == jobs["table2"] == 1
    assert plan.layout.known_answer("md") in plan.all_outputs()


def test_a_registered_strategy_named_in_the_config_gets_its_controllers():
    # committed is in the registry but not in the default config: naming it is all a user does
    plan = Plan(workflow_config(overrides={"evaluation": {"strategies": ["multiple", "committed"]}}))
    evaluated = {dict(j.wildcards)["controller"] for j in plan.jobs("all")
                 if j.rule in ("evaluate", "evaluate_rollout")}
    config = workflow_config()
    expected = {f"ensemble{sub}_{st}" for sub in config["evaluation"]["subsets"] for st in ("multiple", "committed")}
    expected |= {f"ensemble1-5_{st}_{mode}" for st in ("multiple", "committed")
                 for mode in ("bonferroni", "joint", "closed_loop_tested")}
    assert {c for c in evaluated if c.startswith("ensemble")} == expected


def test_one_table_plans_only_what_it_needs():
    plan = Plan(workflow_config())
    jobs = plan.jobs(plan.layout.table("table1", "md"))
    assert set(counts(jobs)) == {"train", "calibrate", "quantile", "ensemble_quantiles", "joint_residuals",
                                 "closed_loop_quantiles", "evaluate", "evaluate_rollout", "evaluate_nominal",
                                 "table1"}
    # A controller's evaluate job writes its cells at every alpha, so it needs every alpha's quantiles.
    assert counts(jobs)["quantile"] == 5 * len(plan.alphas)
    assert counts(jobs)["ensemble_quantiles"] == 2 * len(plan.alphas)  # bonferroni and joint
    assert counts(jobs)["closed_loop_quantiles"] == 6  # closed_loop_tested: each member and the full ensemble
    evaluated = {dict(j.wildcards)["controller"] for j in jobs if j.rule in ("evaluate", "evaluate_rollout")}
    # five members in the paper's mode and in closed_loop_tested, and the ensemble under both strategies in
    # four modes
    assert evaluated == {f"member{s}{m}" for s in range(1, 6) for m in ("", "_closed_loop_tested")} | {
        f"ensemble1-5_{st}{m}" for st in ("single", "multiple")
        for m in ("", "_bonferroni", "_joint", "_closed_loop_tested")}
    assert plan.inputs("table1")["mode_quantiles"] == [
        plan.layout.owner_quantile(f"member{s}_closed_loop_tested", plan.table_alpha) for s in range(1, 6)]
    assert not any("/figures/" in p for j in jobs for p in j.outputs)


def test_all_runs_the_rollout_modes_at_the_tables_and_certificates_alpha_and_deployment_at_the_rest():
    """`all` plans closed_loop_tested's quantiles, cells and (b) states at tables.alpha and certify.alpha only,
    its audit rows and Learn then Test there too; the deployment target adds every other alpha of the grid; with
    evaluation.rollout_every_alpha `all` has the whole grid and no job is split."""
    config = workflow_config(overrides={"certify": {"alpha": 0.1}})
    plan = Plan(config)
    L, tested = plan.layout, "member2_closed_loop_tested"
    assert plan.rollout_alphas == ["0.06", "0.1"] and plan.alphas_of(tested) == ["0.06", "0.1"]
    assert plan.alphas_of("member2") == plan.alphas_of("ensemble1-5_single_joint") == plan.alphas
    wanted = {p for j in plan.jobs("all") for p in j.inputs + j.outputs}
    cells = {a for a in plan.alphas if L.cell(tested, a) in wanted}
    quantiles = {a for a in plan.alphas if L.owner_quantile(tested, a) in wanted}
    assert cells == quantiles == {"0.06", "0.1"}
    assert {a for a in plan.alphas if L.cell("member2", a) in wanted} == set(plan.alphas)
    audit = plan.inputs("coverage_audit")
    assert L.deployed(tested, "0.1") in audit["deployed"] and L.deployed(tested, "0.2") not in audit["deployed"]
    assert L.deployed("member2", "0.2") in audit["deployed"]
    assert [p for p in plan.inputs("risk")["cells"] if f"/{tested}/" in p] == [L.cell(tested, a) for a in ("0.06", "0.1")]
    # the deployment target: the grid's other alphas, in jobs of their own, and an audit at every alpha
    deployment = {p for j in plan.jobs("deployment") for p in j.inputs + j.outputs}
    assert {a for a in plan.alphas if L.cell(tested, a) in deployment} == set(plan.alphas)
    assert set(plan.inputs("deployment_audit")["deployed"]) >= {L.deployed(tested, a) for a in plan.alphas}
    assert producer(plan, L.cell(tested, "0.2")) == ("evaluate_rollout_grid", (("controller", tested),))
    assert producer(plan, L.cell(tested, "0.1")) == ("evaluate_rollout", (("controller", tested),))
    assert producer(plan, L.owner_quantile(tested, "0.2"))[0] == "closed_loop_quantiles_grid"
    assert producer(plan, L.cell("member2", "0.2"))[0] == "evaluate"
    # closed_loop_tested left out of deployment.modes still runs at the grid's other alphas there
    unlisted = Plan(workflow_config(overrides={"deployment": {"modes": ["closed_loop"]}}))
    assert unlisted.deploy_modes == ["closed_loop", "closed_loop_tested"]
    # a deployment target with no mode of its own is the deployment table of `all`'s modes, with no audit
    bare = Plan(workflow_config(overrides={"evaluation": {"rollout_every_alpha": True},
                                           "deployment": {"modes": ["closed_loop_tested"]}}))
    assert bare.deploy_modes == [] and "deployment_audit" not in counts(bare.jobs("deployment"))
    assert bare.inputs("deployment_table")["coverage"] == [bare.layout.coverage_summary("csv")]
    every = Plan(workflow_config(overrides={"evaluation": {"rollout_every_alpha": True}}))
    assert every.rollout_alphas == every.alphas and every.grid_alphas == []
    assert every.deploy_modes == ["closed_loop"]  # closed_loop_tested is all `all`'s
    jobs = counts(every.jobs("all", "deployment"))
    assert "evaluate_rollout_grid" not in jobs and "closed_loop_quantiles_grid" not in jobs
    assert {a for a in every.alphas if every.layout.cell(tested, a)
            in {p for j in every.jobs("all") for p in j.outputs}} == set(every.alphas)


def test_the_subsets_jobs_read_the_evaluate_stages_cells_and_the_full_ensembles_joint_residuals():
    plan = Plan(workflow_config("tests/smoke.yaml"))
    assert plan.subset_jobs == [(2, 2), (2, 3), (3, 3)]
    first = plan.inputs("subset_cells", size="2", last="2")
    assert first["cells"] == [plan.layout.cell(f"ensemble1-2_{st}", 0.06) for st in ("multiple", "single")]
    assert first["members"] == [plan.layout.member(s) for s in (1, 2)] and first["joint"] == []
    last = plan.inputs("subset_cells", size="3", last="3")
    assert last["joint"] == [plan.layout.joint_residuals("1-3")]
    assert len(last["cells"]) == 6  # the full ensemble in each mode and strategy of the evaluate stage
    assert plan.inputs("subset_cells", size="2", last="3")["cells"] == []  # 1+3 and 2-3 are its own


def test_every_subset_of_two_or_more_is_in_exactly_one_subsets_job():
    from hjcp.evaluate.subsets import subsets_of_job

    plan = Plan(workflow_config())
    held = [s for size, last in plan.subset_jobs for s in subsets_of_job(plan.seeds, size, last)]
    assert len(held) == len(set(held)) == sum(comb(5, k) for k in range(2, 6)) == 26


def test_certify_policies_expand_members_and_keep_their_order():
    plan = Plan(workflow_config(overrides={"certify": {"policies": ["members", "ensemble1-5_multiple", "member2"]}}))
    assert plan.cert_policies == ["member1", "member2", "member3", "member4", "member5", "ensemble1-5_multiple"]


def test_a_rule_of_the_registry_and_a_rule_of_the_snakefile_are_the_same_set():
    rules = set()
    for path in [ROOT / "Snakefile", *(ROOT / "workflow/rules").glob("*.smk")]:
        rules |= set(re.findall(r"^rule (\w+):", path.read_text(), flags=re.M))
        rules |= set(re.findall(r"^\s*use rule \w+ as (\w+) with:", path.read_text(), flags=re.M))
    assert rules == set(RULES)


def test_a_target_rule_gathers_the_outputs_of_its_stage():
    plan = Plan(workflow_config("tests/smoke.yaml"))
    assert plan.inputs("draws")["outputs"][0] == plan.layout.draws()
    assert set(plan.inputs("all")["outputs"]) == set(plan.all_outputs()) | {plan.layout.page()}
    assert plan.page_tables()[:2] == [plan.layout.table("table1", "csv"), plan.layout.table("table2", "csv")]
    assert all(p.endswith(".png") for p in plan.page_figures())


def test_subset_labels_and_their_seeds_agree():
    plan = Plan(workflow_config("tests/smoke.yaml"))
    assert plan.subsets == ["1-2", "1-3"] and [plan.subset_seeds(s) for s in plan.subsets] == [[1, 2], [1, 2, 3]]
    assert plan.rollout_seeds("member3") == [3] and plan.rollout_seeds("ensemble1-3") == [1, 2, 3]
    assert parse_subset("1+3") == (1, 3)
    assert yaml.safe_load((ROOT / "tests/smoke.yaml").read_text())["seeds"] == plan.seeds


def test_the_primary_family_is_named_in_the_config_and_refused_past_eight_contrasts():
    plan = Plan(workflow_config(overrides={"primary": {"configurations": ["single_joint", "multiple"]}}))
    assert plan.primary_configurations == ["multiple", "single_joint"]  # Table 1's order, whatever the config's
    assert plan.primary_ensembles == ["ensemble1-5_multiple", "ensemble1-5_single_joint"]
    assert plan.inputs("evaluate_primary", controller="member3") == {
        "members": [plan.layout.member(3)], "quantiles": [plan.layout.quantile(3, 0.06)],
        "plan": [plan.layout.primary_plan()]}
    assert producer(plan, plan.layout.primary_cell("member3", 0.06)) == ("evaluate_primary",
                                                                           (("controller", "member3"),))
    with pytest.raises(ConfigError, match=r"primary.configurations: \['multiple_committed'\] are not"):
        workflow_config(overrides={"primary": {"configurations": ["multiple_committed"]}})
    with pytest.raises(ConfigError, match="12 configurations .* holds at most 8"):
        workflow_config(overrides={"evaluation": {"strategies": ["single", "multiple", "committed"]}})
