"""The workflow config: config.yaml is complete and is the schema's defaults, the docs' key tables are the schema's,
checkpoint validation is one section whose old keys name their new place, and every bad config stops before any
job with one message that names the key, in the CLI and the Snakefile alike (the CLI in-process, the Snakefile
in two real runs that prove the wiring)."""

import dataclasses

import pytest
import yaml
from snakemake.utils import update_config, validate

from conftest import ROOT, copy_workflow, snakemake, workflow_config
from hjcp.core.schema import SCHEMA, ConfigError
from hjcp.learn.config import RUNTIME_FIELDS, VALIDATION_FIELDS, DDPGConfig, recipe_fields, recipe_section
from hjcp.pipeline.config import generated_docs, training_recipe
from hjcp.pipeline.config_checks import validate_config


def test_config_yaml_holds_every_section_at_the_schemas_defaults():
    """The schema's defaults are config.yaml, key for key: a section that config.yaml lacked (coverage, risk,
    draws, subsets.all) ran on a default that no user could read there."""
    config = yaml.safe_load((ROOT / "config.yaml").read_text())
    defaults = {}
    validate(defaults, str(SCHEMA), set_default=True)
    assert defaults == config
    assert set(config) == set(yaml.safe_load(SCHEMA.read_text())["properties"])
    assert validate_config(yaml.safe_load((ROOT / "config.yaml").read_text())) == config  # nothing left to fill


def test_the_docs_key_tables_are_what_the_schema_gives():
    text = (ROOT / "docs/config.md").read_text()
    assert generated_docs(text) == text, "run: python -m hjcp.pipeline.config docs/config.md"
    for key in ("`risk.epsilon`", "`draws.modes`", "`subsets.all`", "`validation.rule`", "`validation.alphas`"):
        assert key in text


MOVED = {"select_by": "rule", "eval_alphas": "alphas", "eval_alpha": "alpha", "eval_threshold": "threshold",
         "eval_every": "every", "eval_trials": "trials", "eval_calibration": "calibration", "select_after": "after"}


@pytest.mark.parametrize("old, new", MOVED.items())
@pytest.mark.parametrize("section", ["train", "recipes.highway"])
def test_an_old_validation_key_is_refused_in_one_line_that_names_its_new_place(old, new, section):
    value = {"select_by": "curve", "eval_alphas": [0.1], "eval_alpha": 0.1, "eval_threshold": 0.0}.get(old, 10)
    override = {"train": {old: value}} if section == "train" else {"recipes": {"highway": {old: value}}}
    with pytest.raises(ConfigError) as caught:
        workflow_config(overrides=override)
    assert str(caught.value).startswith(f"config: {section}.{old}: now {section}.validation.{new}")
    assert "\n" not in str(caught.value)
    assert VALIDATION_FIELDS[new] == old  # the field it sets in a checkpoint is the one it was


def test_validation_is_one_section_mapped_onto_the_checkpoints_fields():
    assert recipe_fields({"validation": {"rule": "curve", "alphas": [0.1, 0.2], "trials": 7, "after": 0.5}}) == {
        "select_by": "curve", "eval_alphas": [0.1, 0.2], "eval_trials": 7, "select_after": 0.5}
    assert recipe_fields({"validation": {"rule": "success", "alpha": 0.1}}) == {"select_by": "success",
                                                                                  "eval_alpha": 0.1}
    # a fixed threshold: the validation filter is not calibrated
    assert recipe_fields({"validation": {"threshold": 0.5}}) == {"eval_threshold": 0.5, "eval_alpha": None}
    # null clears a key that a config underneath set, here the curve's alphas when the rule becomes success
    assert recipe_fields({"validation": {"rule": "success", "alphas": None}}) == {"select_by": "success"}
    assert recipe_fields({"validation": {"alphas": None, "rule": "curve"}}) == {"select_by": "curve",
                                                                                 "eval_alphas": None}
    with pytest.raises(ValueError, match=r"train.validation.alphas applies to the curve rule only, and the rule "
                                         r"here is 'success': set alphas: null, or rule: curve"):
        recipe_fields({"validation": {"rule": "success", "alphas": [0.1]}})
    with pytest.raises(ValueError, match="train.validation.threshold applies to the success rule only"):
        recipe_fields({"validation": {"rule": "curve", "threshold": 0.0}})
    with pytest.raises(ValueError, match="alpha and threshold are both set"):
        recipe_fields({"validation": {"alpha": 0.1, "threshold": 0.0}})


@pytest.mark.parametrize("fields", [
    {}, {"select_by": "curve", "eval_alphas": [0.1, 0.3]}, {"select_by": "curve"}, {"eval_alpha": None},
    {"eval_alpha": None, "eval_threshold": 0.25}, {"eval_alpha": 0.2, "eval_every": 7, "select_after": 0.0}])
def test_a_recipes_section_and_its_checkpoint_fields_round_trip(fields):
    whole = {k: v for k, v in dataclasses.asdict(DDPGConfig(**fields)).items() if k not in RUNTIME_FIELDS}
    back = recipe_fields(recipe_section(whole))
    # what the section leaves out is the other rule's fields, at their defaults; the rest comes back as it was
    dropped = set(whole) - set(back)
    assert {k: back[k] for k in back} == {k: whole[k] for k in back}
    assert dropped <= {"eval_alphas", "eval_alpha", "eval_threshold"}
    assert all(whole[k] == DDPGConfig.__dataclass_fields__[k].default for k in dropped)
    assert DDPGConfig.from_dict(back) == DDPGConfig(**fields)


def test_train_overrides_a_recipes_validation_key_by_key():
    config = workflow_config(overrides={"train": {"validation": {"trials": 20}}})
    assert training_recipe(config)["eval_trials"] == 20
    assert training_recipe(config)["select_by"] == "curve" and training_recipe(config)["select_after"] == 0.18
    switched = workflow_config(overrides={"train": {"validation": {"rule": "success", "alphas": None}}})
    assert "eval_alphas" not in training_recipe(switched) and training_recipe(switched)["select_by"] == "success"
    with pytest.raises(ConfigError, match="recipes.highway with train.validation.alphas applies to the curve"):
        workflow_config(overrides={"train": {"validation": {"rule": "success"}}})


# Configs that must stop before any job, and what the message must name. The CLI
# (hjcp.pipeline.config_checks.validate_config) and the Snakefile run the same checks
# (hjcp.pipeline.config_checks.config_problems), so both refuse each one alike.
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
    ({"train": {"select_by": "success"}}, ["train.select_by: now train.validation.rule"]),
    ({"train": {"validation": {"rule": "success"}}}, ["validation.alphas applies to the curve rule only"]),
    ({"train": {"validation": {"every": 0}}}, ["validation", "every", "minimum"]),
    ({"evaluation": {"modes": ["per_member", "adaptive"]}},
     ["evaluation.modes", "'adaptive' has no fixed quantile", "snakemake -c2 adaptive"]),
    ({"draws": {"modes": ["per_member", "adaptive"]}}, ["draws.modes", "'adaptive' has no fixed quantile"]),
    ({"deployment": {"modes": ["adaptive"]}}, ["deployment.modes", "'adaptive' is not a mode calibrated by rollouts"]),
    ({"adaptive": {"trials": 130}}, ["adaptive.trials = 130 is not a multiple of adaptive.batch = 50"]),
    ({"adaptive": {"step": -1}}, ["step", "minimum"]),
    ({"adaptive": {"shifts": {"highway": {"sideways": {"env": {"oncoming": "rear"}}}}}},
     ["adaptive.shifts.highway.sideways", "oncoming", "'rear'"]),
    ({"adaptive": {"shifts": {"highway": {"none": {}}}}}, ["adaptive.shifts.highway.none", "training distribution"]),
    ({"adaptive": {"shifts": {"pendulum": {}}}}, ["adaptive.shifts", "['pendulum'] are no systems"]),
    ({"adaptive": {"shifts": {"highway": {"far": {"initial": "moon"}}}}}, ["initial", "enum"]),
]


@pytest.mark.parametrize("override, names", BAD_CONFIGS)
def test_a_bad_config_over_config_yaml_stops_naming_key_and_rule(override, names):
    with pytest.raises(ConfigError) as caught:
        workflow_config(overrides=override)
    message = " ".join(str(caught.value).split())
    for name in names:
        assert name in message, message


@pytest.mark.parametrize("override, names", BAD_CONFIGS)
@pytest.mark.parametrize("over_the_defaults", [True, False], ids=["over config.yaml", "alone"])
def test_the_cli_refuses_what_the_snakefile_refuses(override, names, over_the_defaults, tmp_path, capsys):
    """`hjcp train --config` reads one file: the override written over config.yaml, as the Snakefile merges it,
    or the override alone, with the schema's defaults. Either way it stops before training, naming the key."""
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


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    return copy_workflow(tmp_path_factory.mktemp("fresh"))


@pytest.mark.slow
@pytest.mark.parametrize("override, names", [
    ({"alphas": [0.06, 1.5]}, ["alphas", "exclusiveMaximum"]),  # the schema's validation, in the Snakefile
    ({"train": {"eval_trials": 20}}, ["train.eval_trials: now train.validation.trials"]),  # the moved key
    ({"tables": {"alpha": 0.05}}, ["tables.alpha", "not in alphas"]),  # hjcp.pipeline.config_checks
], ids=["schema", "moved key", "config checks"])
def test_the_snakefile_stops_a_bad_config_before_any_job(fresh, tmp_path, override, names):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(override))
    proc = snakemake("-n", "all", "--configfile", str(path), cwd=fresh, check=False)
    message = proc.stdout + proc.stderr
    assert proc.returncode != 0 and "Job stats" not in message
    for name in names:
        assert name in message, message[-3000:]


def test_calibrations_by_rollouts_take_the_deployment_settings_without_its_modes_and_unordered():
    from hjcp.pipeline.config import closed_loop_settings
    from hjcp.safety.closed_loop import ClosedLoopSettings

    config = workflow_config()
    settings = closed_loop_settings(config)
    assert "modes" not in settings and ClosedLoopSettings(**settings) == ClosedLoopSettings.from_config(
        config["deployment"])
    shuffled = {**config, "deployment": dict(reversed(list(config["deployment"].items())), modes=["closed_loop"])}
    assert list(closed_loop_settings(shuffled).items()) == list(settings.items())  # the same parameters, in order
