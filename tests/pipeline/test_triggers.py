"""What an edit or a config change reruns: exactly the stages whose code or parameters changed, and what reads them.

Snakemake reruns a job whose outputs are missing, whose inputs changed, or whose parameters changed (the code
digest of hjcp.pipeline.provenance among them), and then every job that reads its outputs. The model below
reads the same three things from the library, without Snakemake: the plan's jobs (hjcp.pipeline.plan) before
and after, the digests of each rule's code entry in a copy of the package, and the training parameters that
the train rule tracks. Every case is checked against the model in milliseconds, and three against a real
dry run on a copy of the smoke run, so that the model is Snakemake's.
"""

import shutil

import pytest
import yaml

from conftest import (SMOKE, SMOKE_RESULTS, SMOKE_SEEDS, SMOKE_SUBSETS, edited_digests, rule_entries, snakemake,
                      workflow_config)
from hjcp.pipeline.config import checkpoint_selection, training_recipe
from hjcp.pipeline.plan import Plan
from hjcp.pipeline.provenance import tracked

def code_entries() -> dict[str, str]:
    """Each rule's code entry (conftest.rule_entries, without the scripts)."""
    return {rule: entry for rule, (entry, _) in rule_entries().items()}


def rerun_jobs(before: Plan, after: Plan, changed_rules=(), targets=("all",)) -> list:
    """The jobs that Snakemake reruns when a run made under ``before`` is asked for ``targets`` under ``after``:
    those that are new or read other files, those of ``changed_rules`` (whose parameters changed), every job
    that reads what one of those writes, and then the target rules that gather them."""
    old = {job.outputs: job.inputs for job in before.jobs(*targets)}
    jobs = after.jobs(*targets)
    rerun = {job for job in jobs if job.rule in changed_rules or old.get(job.outputs) != job.inputs}
    while True:
        written = {path for job in rerun for path in job.outputs}
        more = {job for job in jobs if job not in rerun and written & set(job.inputs)}
        if not more:
            break
        rerun |= more
    gathered = [job for job in jobs if job.rule in targets and rerun]
    return sorted(rerun | set(gathered), key=lambda job: (job.rule, job.outputs))


def reruns(before: Plan, after: Plan, changed_rules=()) -> set[str]:
    return {job.rule for job in rerun_jobs(before, after, changed_rules)}


def config_changed_rules(before: dict, after: dict) -> set[str]:
    """The rules whose config parameters differ, beyond those that the plan's inputs show: the train rule
    tracks the running system's recipe and the checkpoint choice's alphas (what common.smk passes it)."""
    train = tracked("train", training_recipe(before)) != tracked("train", training_recipe(after))
    return {"train"} if train or checkpoint_selection(before) != checkpoint_selection(after) else set()


DOWNSTREAM_OF_TRAIN = {"train", "calibrate", "quantile", "quantiles", "evaluate", "evaluate_rollout",
                       "evaluate_selection", "eval_summary", "certify", "certify_summary", "table1", "table2",
                       "cell_figure", "fig3b_certificate", "fig4_env", "value_slice", "member_figures",
                       "joint_residuals", "ensemble_quantiles", "closed_loop_quantiles", "coverage_audit",
                       "coverage_summary", "coverage_validity", "risk", "risk_table", "subset_cells",
                       "subsets_table", "primary_plan", "evaluate_primary", "primary_table", "findings",
                       "results_page", "all"}
FIGURES = {"cell_figure", "fig3b_certificate", "fig4_env", "value_slice", "member_figures",
           "coverage_validity", "subsets_table", "findings", "results_page", "all"}  # subsets_table draws one

# An edit of the library (module, text, replacement) or of the smoke config, and the rules it must rerun.
TRIGGERS = {
    "nothing changed": (None, set()),
    "a DDPGConfig default": (("hjcp.learn.config", "    tau: float = 0.005  #", "    tau: float = 0.006  #"),
                             DOWNSTREAM_OF_TRAIN),
    "a comment in the config": (("hjcp.learn.config", "    tau: float = 0.005  #", "    tau: float = 0.005  # edited:"),
                                set()),
    "a docstring in ddpg.py": (("hjcp.learn.ddpg", '"""The discounted safety backup,', '"""The discounted backup,'),
                               set()),
    "the table code": (("hjcp.report.tables", 'INTERVAL = "95% Wilson"', 'INTERVAL = "95 % Wilson"'),
                       {"table1", "table2", "risk_table", "findings", "results_page", "all"}),
    "the figure code": (("hjcp.report.figures.base", "def save(fig", "_UNUSED = 1\n\n\ndef save(fig"), FIGURES),
    # The workflow builds a system through a registry string (hjcp.systems.SYSTEMS), not an import: the string
    # is the dependency, so any system's code reruns what builds one (before, this planned nothing).
    "another system's dynamics": (("hjcp.systems.double_integrator", "INITIAL_HIGH = (1.0, 1.5)",
                                   "INITIAL_HIGH = (1.0, 1.25)"), DOWNSTREAM_OF_TRAIN | {"evaluate_nominal"}),
    "train.log_every": ({"train": {"log_every": 25}}, set()),
    "train.tau in the config": ({"train": {"tau": 0.006}}, DOWNSTREAM_OF_TRAIN),
}
CODE_EDITS = {name: edit for name, (edit, _) in TRIGGERS.items() if isinstance(edit, tuple)}


@pytest.fixture(scope="session")
def digests(tmp_path_factory):
    return edited_digests(tmp_path_factory.mktemp("digests"), set(code_entries().values()), CODE_EDITS)


def modelled_reruns(change: str, digests: dict) -> set[str]:
    edit, _ = TRIGGERS[change]
    before = workflow_config("tests/smoke.yaml")
    after = workflow_config("tests/smoke.yaml", overrides=edit if isinstance(edit, dict) else None)
    changed = config_changed_rules(before, after)
    if change in CODE_EDITS:
        changed |= {rule for rule, entry in code_entries().items()
                    if digests[change][entry] != digests["before"][entry]}
    return reruns(Plan(before), Plan(after), changed)


@pytest.mark.parametrize("change", list(TRIGGERS))
def test_an_edit_reruns_exactly_the_stages_whose_code_or_parameters_changed(change, digests):
    assert modelled_reruns(change, digests) == TRIGGERS[change][1]


def overlay(**changes) -> dict:
    config = yaml.safe_load(SMOKE.read_text())
    for section, values in changes.items():
        config[section] = {**config.get(section, {}), **values} if isinstance(values, dict) else values
    return config


CONFIG_CHANGES = {
    # The smoke recipe chooses checkpoints on its own curve (validation.alphas), so a new alpha on the grid
    # retrains no member, only adds the alpha's quantiles and what reads them.
    "a new alpha": (overlay(alphas=[0.06, 0.2, 0.1]), {"quantile": 3}),
    # A validation on the whole grid (validation.alphas: null) retrains every member, and so does a new bar.
    "validation on the grid": (overlay(alphas=[0.06, 0.2, 0.1],
                                       train={"validation": {"alphas": None, "every": 100, "trials": 20,
                                                             "calibration": 50}}), {"train": 3}),
    "a looser quality bar": (overlay(quality={"max_violation": 0.1}), {"train": 3}),
    # A new subset: its two controllers, what gathers cells, and the one subsets job that holds it, which now
    # reads its evaluate cells instead of running them.
    "a new subset": (overlay(evaluation={"subsets": SMOKE_SUBSETS + ["2+3"]}),
                     {"evaluate": 2, "subset_cells": 1, "eval_summary": 1, "table2": 1, "subsets_table": 1,
                      "findings": 1, "results_page": 1, "all": 1}),
}


def modelled_jobs(config: dict) -> dict[str, int]:
    """Rule -> the jobs of it that the model reruns when the smoke run is asked for ``all`` under ``config``."""
    before, after = workflow_config("tests/smoke.yaml"), workflow_config(overrides=config)
    jobs = rerun_jobs(Plan(before), Plan(after), config_changed_rules(before, after))
    counts = {}
    for job in jobs:
        counts[job.rule] = counts.get(job.rule, 0) + 1
    return counts


@pytest.mark.parametrize("change", list(CONFIG_CHANGES))
def test_a_config_change_reruns_only_what_it_changes(change):
    config, expected = CONFIG_CHANGES[change]
    jobs = modelled_jobs(config)
    for rule, n in expected.items():
        assert jobs.get(rule, 0) == n, (rule, jobs)
    if change == "a new alpha":
        assert "train" not in jobs
    if change == "a new subset":
        assert set(jobs) == set(expected)


# -- the model is Snakemake's --------------------------------------------------------------------------------

def planned(work, configfile="smoke.yaml") -> dict[str, int]:
    out = snakemake("-n", "all", "--configfile", configfile, cwd=work).stdout
    if "Nothing to be done" in out:
        return {}
    counts = {}
    for line in out[out.index("Job stats:"):].splitlines()[3:]:
        parts = line.split()
        if len(parts) != 2 or parts[0] == "total":
            break
        counts[parts[0]] = int(parts[1])
    return counts


@pytest.fixture(scope="module")
def trigger_run(smoke_run, tmp_path_factory):
    dest = tmp_path_factory.mktemp("triggers") / "run"
    shutil.copytree(smoke_run, dest, symlinks=True)  # copy2 keeps the mtimes Snakemake compares
    return dest


def test_snakemake_reruns_nothing_of_a_finished_run_and_what_the_model_says_after_an_edit(trigger_run, digests):
    assert planned(trigger_run) == {}
    module, old, new = CODE_EDITS["the table code"]
    path = trigger_run / "src" / (module.replace(".", "/") + ".py")
    text = path.read_text()
    path.write_text(text.replace(old, new))
    try:
        found = planned(trigger_run)
    finally:
        path.write_text(text)
    assert set(found) == modelled_reruns("the table code", digests) == TRIGGERS["the table code"][1]


def test_snakemake_reruns_what_the_model_says_after_a_config_change(trigger_run):
    config, _ = CONFIG_CHANGES["a new subset"]
    (trigger_run / "more_subsets.yaml").write_text(yaml.safe_dump(config))
    assert planned(trigger_run, "more_subsets.yaml") == modelled_jobs(config)
    assert (trigger_run / SMOKE_RESULTS / "members/seed1.pt").exists() and len(SMOKE_SEEDS) == 3
