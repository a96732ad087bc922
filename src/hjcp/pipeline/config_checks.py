"""The whole-config checks that the Snakefile and the CLI share: the schema, then what the schema cannot say.

Apart from ``hjcp.pipeline.config`` because these checks read the registries of
strategies, modes and controller names: the learner, which checks its own
``train:`` keys against the schema there, must not depend on them.
"""

from __future__ import annotations

import os

from hjcp.core.schema import ConfigError
from hjcp.pipeline.config import training_recipe


def validate_config(config: dict, source: str | os.PathLike = "config") -> dict:
    """Check ``config`` against the workflow's schema and fill in its defaults, as the Snakefile does.

    The same schema and the same validator (Snakemake's) serve the workflow and
    the CLI, so a value one accepts the other accepts too. A failure is a
    ConfigError naming ``source``, the key and the schema rule it broke.
    """
    from snakemake.exceptions import WorkflowError
    from snakemake.utils import validate

    from hjcp.core.schema import SCHEMA, unknown_keys

    misspelt = unknown_keys(config)
    if misspelt:
        raise ConfigError(f"{source}: " + "; ".join(misspelt))
    try:
        validate(config, str(SCHEMA), set_default=True)
    except WorkflowError as exc:
        detail = " ".join(str(exc).split())
        raise ConfigError(f"{source}: {detail}") from None
    problems = config_problems(config)
    if problems:
        raise ConfigError(f"{source}: " + "; ".join(problems))
    return config


def ensemble_configurations(config: dict) -> list[str]:
    """Every ensemble configuration of the evaluation (each strategy in each mode), as Table 1 keys them, in its
    column order: mode by mode, strategies in registry order."""
    from hjcp.evaluate.names import configuration
    from hjcp.safety.modes import ordered as in_mode_order
    from hjcp.safety.strategies import ordered as in_strategy_order

    return [configuration(st, m) for m in in_mode_order(config["evaluation"]["modes"])
            for st in in_strategy_order(config["evaluation"]["strategies"])]


def primary_configurations(config: dict) -> list[str]:
    """The primary family's configurations (``primary.configurations``, or every one of
    ``ensemble_configurations``), in Table 1's column order."""
    every = ensemble_configurations(config)
    named = (config.get("primary") or {}).get("configurations")
    return every if named is None else [c for c in every if c in named]


def primary_problems(config: dict, problems: list[str]) -> list[str]:
    """What keeps the primary family from being planned: a configuration the evaluation lacks, or more than
    ``hjcp.evaluate.primary.MAX_CONTRASTS``."""
    from hjcp.evaluate.primary import MAX_CONTRASTS

    if problems:  # an unknown strategy or mode, reported already
        return []
    named = (config.get("primary") or {}).get("configurations")
    every = ensemble_configurations(config)
    if named is not None:
        unknown = [c for c in named if c not in every]
        if unknown:
            return [f"primary.configurations: {unknown} are not configurations of the evaluation; those are {every}"]
    chosen = primary_configurations(config)
    if len(chosen) > MAX_CONTRASTS:
        return [f"primary.configurations: {len(chosen)} configurations (null means every one of evaluation's "
                f"strategies and modes); the primary family holds at most {MAX_CONTRASTS}, so name them"]
    return []


def config_problems(config: dict) -> list[str]:
    """What in a schema-valid config cannot run, one message per problem: the checks beyond the schema.

    The Snakefile and the CLI both run this one list, so that neither accepts a
    config the other refuses: unknown strategies and calibration modes, ``env:``
    options the system does not take, the system's recipe
    (``training_recipe``), the tables' and certificate's alphas, and seeds that
    subsets and policies name but ``seeds`` lacks.
    """
    from hjcp.safety.modes import MODES, config_problems as mode_problems, rollout_modes
    from hjcp.core.layout import alpha_label
    from hjcp.evaluate.names import parse_controller, parse_subset
    from hjcp.safety.strategies import config_problems as strategy_problems
    from hjcp.systems import SYSTEMS, check_options

    problems = strategy_problems(config) + mode_problems(config)
    strangers = sorted(set(config.get("recipes") or {}) - set(SYSTEMS))
    if strangers:
        problems.append(f"recipes: {strangers} are no systems; the systems are {sorted(SYSTEMS)}")
    for check in (lambda: check_options(config["env"]), lambda: training_recipe(config)):
        try:
            check()
        except ValueError as exc:
            problems.append(str(exc))
    alphas = [alpha_label(a) for a in config["alphas"]]
    for name in ("tables", "certify"):
        alpha = alpha_label(config[name]["alpha"])
        if alpha not in alphas:
            problems.append(f"{name}.alpha = {alpha} is not in alphas {alphas}")
    deployment = config.get("deployment") or {}
    problems += [f"deployment.modes: {name!r} is {'no' if name not in MODES else 'not a'} mode calibrated by rollouts; "
                 f"those are {rollout_modes(MODES)}"
                 for name in deployment.get("modes", []) if name not in MODES or not MODES[name].closed_loop]
    problems += primary_problems(config, problems)
    draws = config.get("draws") or {}
    problems += [f"draws.modes: unknown calibration mode {name!r}; known modes: {list(MODES)}"
                 for name in draws.get("modes", []) if name not in MODES]
    problems += [f"draws.modes: {name!r} has no fixed quantile to evaluate in cells; it runs in its own target "
                 "(snakemake -c2 adaptive)" for name in draws.get("modes", []) if name in MODES and MODES[name].online]
    if draws and int(draws.get("size", 5)) > len(draws.get("pool", [])):
        problems.append(f"draws.size = {draws['size']} is larger than the pool of {len(draws['pool'])} seeds")
    problems += adaptive_problems(config)
    seeds = [int(s) for s in config["seeds"]]
    for label in config["evaluation"]["subsets"]:
        unknown = sorted(set(parse_subset(label)) - set(seeds))
        if unknown:
            problems.append(f"evaluation.subsets entry {label!r} names seeds {unknown} that are not in seeds {seeds}")
    for policy in config["certify"]["policies"]:
        if policy == "members" or any(policy in p for p in problems):  # an unknown strategy, reported above
            continue
        try:
            unknown = sorted(set(parse_controller(policy).members) - set(seeds))
        except ValueError as exc:
            problems.append(f"certify.policies entry {policy!r}: {exc}")
            continue
        if unknown:
            problems.append(f"certify.policies entry {policy!r} names seeds {unknown} that are not in seeds {seeds}")
    return problems


def adaptive_shifts(config: dict) -> dict:
    """The adaptive target's distributions for the config's system: ``none`` (the training distribution), then
    each shift of ``adaptive.shifts.<system>``, name -> its mapping."""
    from hjcp.evaluate.adaptive import DEFAULT_SHIFT

    system = config["env"].get("system", "highway")
    shifts = ((config.get("adaptive") or {}).get("shifts") or {}).get(system) or {}
    return {DEFAULT_SHIFT: {}, **{str(k): dict(v or {}) for k, v in shifts.items()}}


def adaptive_problems(config: dict) -> list[str]:
    """What in the adaptive section cannot run: trials that are no whole number of batches, shifts of no known
    system, a shift named like the training distribution or unfit for a file name, and a shift the system
    cannot take."""
    import re

    from hjcp.evaluate.adaptive import DEFAULT_SHIFT
    from hjcp.systems import SYSTEM_HOOKS, SYSTEMS, check_options

    section = config.get("adaptive") or {}
    problems = []
    trials, batch = int(section.get("trials", 5000)), int(section.get("batch", 50))
    if trials % batch:
        problems.append(f"adaptive.trials = {trials} is not a multiple of adaptive.batch = {batch}")
    shifts = section.get("shifts") or {}
    strangers = sorted(set(shifts) - set(SYSTEMS))
    if strangers:
        problems.append(f"adaptive.shifts: {strangers} are no systems; the systems are {sorted(SYSTEMS)}")
    system = config["env"].get("system", "highway")
    for name, shift in (shifts.get(system) or {}).items():
        where = f"adaptive.shifts.{system}.{name}"
        if not re.fullmatch(r"[a-z][a-z0-9_]*", str(name)) or name == DEFAULT_SHIFT:
            problems.append(f"{where}: a shift's name is lower case letters, digits and _, and not "
                            f"{DEFAULT_SHIFT!r} (the training distribution)")
        try:
            check_options({**config["env"], **(shift or {}).get("env", {})})
        except ValueError as exc:
            problems.append(f"{where}: {exc}")
        if (shift or {}).get("initial") == "hard_reset" and "hard_reset" not in SYSTEM_HOOKS.get(system, ()):
            problems.append(f"{where}: initial hard_reset, but system {system!r} has no hard_reset box")
    return problems
