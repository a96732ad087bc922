"""The second system's known answer, end to end: the double integrator's members against its true safe set.

The workflow's ``known_answer`` target runs from an empty results folder on
``configs/double_integrator.yaml``, on two of its members (tests/known_answer_members.yaml; the suite starts it
in the background), and every member must meet the goals that make the system worth having: a learned safe set
close to the true one, a filter that fails only where no controller can help, and Lemma 1's coverage. A recipe
that regresses (a highway key that reaches this system, say) fails here.
"""

import dataclasses

import pandas as pd
import pytest
import yaml

from conftest import KNOWN_ANSWER, ROOT, workflow_config
from hjcp.pipeline.config import training_recipe
from hjcp.pipeline.config_checks import validate_config
from hjcp.learn.config import RUNTIME_FIELDS, DDPGConfig, recipe_fields
from hjcp.learn.member import read_checkpoint

CONFIG = "configs/double_integrator.yaml"
# The goals, at tables.alpha (0.06).
MIN_IOU = 0.90  # of each member's {V > 0} with the true safe set
MAX_EXCESS_VIOLATION = 0.01  # Algorithm 1's violation rate over the share of trials that start outside it
# Lemma 1's one-sided exact test on each member's fresh states may not reject, at a family-wise level of 5% over
# the members (Bonferroni): at 5% each, a correct procedure would fail one of three members 14% of the time.
FAMILY_LEVEL = 0.05


def test_each_system_trains_on_its_own_recipe_alone():
    highway_recipe = yaml.safe_load((ROOT / "config.yaml").read_text())["recipes"]["highway"]
    own = yaml.safe_load((ROOT / CONFIG).read_text())["recipes"]["double_integrator"]
    assert training_recipe(workflow_config(CONFIG)) == recipe_fields(own)
    smoke = yaml.safe_load((ROOT / "tests/smoke.yaml").read_text())
    merged = {**highway_recipe, **smoke["train"],
              "validation": {**highway_recipe["validation"], **smoke["train"]["validation"]}}
    assert training_recipe(workflow_config("tests/smoke.yaml")) == recipe_fields(merged)
    # The highway's tuning keys stay the highway's: none that the double integrator's recipe leaves out reaches it.
    leaked = set(recipe_fields(highway_recipe)) - set(recipe_fields(own))
    assert leaked and not leaked & set(training_recipe(workflow_config(CONFIG)))
    # a minimal file (the CLI's) trains on config.yaml's recipe, the schema's default, as the workflow does
    assert training_recipe(validate_config({})) == training_recipe(workflow_config())


@pytest.fixture(scope="module")
def known(known_answer_run):
    """The known-answer run (conftest.RUNS, started in the background at the session's start) and its config."""
    return known_answer_run, workflow_config(*KNOWN_ANSWER)


def test_every_member_meets_the_known_answer(known):
    work, config = known
    table = pd.read_csv(work / config["results"] / "known_answer/summary.csv")
    assert sorted(table.member) == sorted(config["seeds"])
    assert (table.alpha == config["tables"]["alpha"]).all()
    assert (table.trials == config["evaluation"]["trials"]).all()
    for row in table.itertuples():
        failed = []
        if not row.iou_true >= MIN_IOU:
            failed.append(f"IoU with the true safe set {row.iou_true:.3f} < {MIN_IOU}")
        if not row.violation <= row.unavoidable + MAX_EXCESS_VIOLATION:
            failed.append(f"violation {row.violation:.3f} > unavoidable {row.unavoidable:.3f} + {MAX_EXCESS_VIOLATION}")
        if not row.coverage_own_p >= FAMILY_LEVEL / len(table):
            failed.append(f"Lemma 1's test rejects: coverage {row.coverage_own:.3f}, p = {row.coverage_own_p:.4f} "
                          f"< {FAMILY_LEVEL} / {len(table)}")
        assert not failed, f"member {row.member}: " + "; ".join(failed)
    # pi_nom alone cruises into the wall: the filter is what docks.
    assert (table.nominal_violation > 0.9).all() and (table.success > 0.9).all()


def test_the_members_carry_the_recipe_they_trained_on(known):
    work, config = known
    expected = dataclasses.asdict(DDPGConfig.from_dict(training_recipe(config)))
    for seed in config["seeds"]:
        stored = read_checkpoint(work / config["results"] / f"members/seed{seed}.pt")["config"]
        assert {k: v for k, v in stored.items() if k not in RUNTIME_FIELDS} == \
            {k: v for k, v in expected.items() if k not in RUNTIME_FIELDS}
        assert stored["progress_weight"] == 0.0


def test_the_summary_is_a_valid_markdown_table(known):
    work, config = known
    lines = (work / config["results"] / "known_answer/summary.md").read_text().splitlines()
    rows = [line for line in lines if line.startswith("|")]
    assert len(rows) == 2 + len(config["seeds"])
    assert len({row.count("|") for row in rows}) == 1  # every row has the header's cells


def test_the_safe_sets_figure_is_written(known):
    work, config = known
    stem = work / config["results"] / "known_answer/safe_sets"
    assert stem.with_suffix(".png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert stem.with_suffix(".pdf").read_bytes()[:5] == b"%PDF-"
