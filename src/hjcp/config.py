"""Reading the workflow config: one YAML file whose sections the library stages read."""

from __future__ import annotations

import functools
import os
from pathlib import Path

import yaml


class ConfigError(ValueError):
    """A config file or key that cannot be used; the message names it."""


def load_config(path: str | os.PathLike) -> dict:
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such config file")
    try:
        config = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({exc})") from exc
    if not isinstance(config, dict):
        raise ConfigError(f"{path}: the config must be a mapping of sections, got {type(config).__name__}")
    return config


SCHEMA = Path(__file__).with_name("schemas") / "config.schema.yaml"


@functools.cache
def _schema() -> dict:
    return yaml.safe_load(SCHEMA.read_text())


def check_section(section: str, values: dict) -> None:
    """Check one config section's ``values`` against its part of the schema, with integers that must be ints.

    This is how ``DDPGConfig`` checks itself, so the schema is the one place
    that bounds every training key. A failure names ``section.key``.
    """
    from jsonschema import Draft202012Validator, validators

    strict_int = Draft202012Validator.TYPE_CHECKER.redefine(
        "integer", lambda _, value: isinstance(value, int) and not isinstance(value, bool))
    validator = validators.extend(Draft202012Validator, type_checker=strict_int)(_schema()["properties"][section])
    errors = sorted(validator.iter_errors(values), key=lambda e: [str(part) for part in e.absolute_path])
    if errors:
        error = errors[0]
        where = ".".join([section, *(str(part) for part in error.absolute_path)])
        if error.validator == "additionalProperties":
            where = section
        raise ConfigError(f"{where}: {error.message} (schema rule {error.validator!r})")


def schema_keys(section: str) -> set[str]:
    """The keys a config section may hold."""
    return set(_schema()["properties"][section]["properties"])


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


def resolve_device(device: str | None) -> str:
    """``auto`` picks CUDA when it is available, else the CPU; ``cuda`` without a GPU is an error."""
    import torch

    device = device or "auto"
    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device not in ("cpu", "cuda") and not device.startswith("cuda:"):
        raise ConfigError(f"device must be auto, cpu or cuda, got {device!r}")
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError(f"device is {device!r} but torch sees no CUDA device")
    return device
