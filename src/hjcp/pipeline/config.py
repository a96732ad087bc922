"""Reading the workflow config: one YAML file whose sections the library stages read."""

from __future__ import annotations

import os
from pathlib import Path

import yaml

from hjcp.core.schema import ConfigError


def load_config(path: str | os.PathLike) -> dict:
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such config file")
    try:
        config = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({' '.join(str(exc).split())})") from exc
    if not isinstance(config, dict):
        raise ConfigError(f"{path}: the config must be a mapping of sections, got {type(config).__name__}")
    return config


def running_system(config: dict) -> str:
    """The ``env.system`` a config runs (the default system where it names none)."""
    from hjcp.systems import DEFAULT_SYSTEM

    return (config.get("env") or {}).get("system", DEFAULT_SYSTEM)


def training_recipe(config: dict) -> dict:
    """The ``train:`` settings a run trains with: its system's ``recipes`` entry, overridden by ``train:``.

    Only the running system's recipe is read, so a key tuned for one system
    never reaches another. A config without a recipe for the running system is
    an error, as its members would silently train on the dataclass defaults;
    only a config that gives no recipes at all and runs the default system (a
    minimal file for the CLI) trains on those defaults. A key that needs a method
    the system lacks (``hjcp.systems.RECIPE_HOOKS``), such as ``progress_weight``
    on a system without ``progress(x, u)``, is an error too.
    """
    from hjcp.systems import DEFAULT_SYSTEM, recipe_problems

    system = running_system(config)
    recipes = config.get("recipes") or {}
    if system not in recipes and (recipes or system != DEFAULT_SYSTEM):
        raise ConfigError(f"recipes: no training recipe for system {system!r} (the config has recipes for "
                          f"{sorted(recipes)}); add recipes.{system}, as configs/double_integrator.yaml does for "
                          "its system")
    recipe = {**(recipes.get(system) or {}), **(config.get("train") or {})}
    problems = recipe_problems(system, recipe)
    if problems:
        raise ConfigError("; ".join(problems))
    return recipe


def checkpoint_selection(config: dict) -> dict:
    """What a member's checkpoint choice reads beyond its recipe: under ``select_by: curve``, the alphas
    (the recipe's ``eval_alphas``, or else the alpha grid) and ``quality.max_violation`` on which each
    validation judges the member's alpha curve; under ``select_by: success``, nothing (it validates at
    ``eval_alpha`` alone). The train rule and ``hjcp train`` both pass this to ``train_member``, so changing
    either key retrains exactly the members it changes, and a recipe with ``eval_alphas`` leaves the members
    alone when the grid changes."""
    from hjcp.learn.config import DDPGConfig

    recipe = training_recipe(config)
    if recipe.get("select_by", DDPGConfig.__dataclass_fields__["select_by"].default) != "curve":
        return {}
    alphas = recipe.get("eval_alphas") or config["alphas"]
    return {"alphas": [float(a) for a in alphas], "max_violation": float(config["quality"]["max_violation"])}
