"""The registry of systems by name, behind the ``Env`` protocol (``hjcp.core.protocols``) that each implements.

A system is one module holding its dynamics, failure margin, nominal
controller, network features and training reset box. The learner, the
calibration, the filters, the rollouts and the workflow reach it only through
``Env``, and build it from a config's ``env:`` mapping with ``make_env``.
Adding a system is one module plus its entries here (``SYSTEMS``,
``SYSTEM_OPTIONS``, ``SYSTEM_HOOKS``); the config schema names no system, so
the registry checks a config's ``env:`` before any job runs.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping

from hjcp.core.protocols import Env

# name -> "module:class"; imported on first use, so that the workflow can name a system without torch.
SYSTEMS = {
    "highway": "hjcp.systems.highway:Highway",
    "double_integrator": "hjcp.systems.double_integrator:DoubleIntegrator",
}
DEFAULT_SYSTEM = "highway"
# What the workflow needs to know before it imports a system (tests keep both true to the classes):
# systems with a known answer (safe(x), value_iteration) get the known_answer stage, and
# fig4_env draws highway scenes only.
KNOWN_ANSWER_SYSTEMS = ("double_integrator",)
SCENE_FIGURE_SYSTEMS = ("highway",)
# Each system's constructor keywords, with the JSON-schema rule of each value, so that a config's env: section is
# checked before any job runs and without importing the system (a test keeps the keywords true to the classes).
_POSITIVE = {"type": "number", "exclusiveMinimum": 0}
SYSTEM_OPTIONS = {
    "highway": {
        "oncoming": {"type": "string", "enum": ["front", "lateral"]},  # front: the public code; lateral: the prose
        "dt": _POSITIVE,
        "horizon": {"type": "integer", "minimum": 1},
        "goal_y": {"type": "number"},
        "collision_radius": _POSITIVE,
        "road": {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2},
    },
    "double_integrator": {
        "dt": _POSITIVE,
        "horizon": {"type": "integer", "minimum": 1},
        "wall": {"type": "number"},  # position of the wall
        "a_max": _POSITIVE,  # largest braking or acceleration
        "goal": {"type": "number"},  # docking position, before the wall
        "goal_speed": _POSITIVE,  # docking speed limit
        "margin_cap": _POSITIVE,  # cap of the margin h
        "v_cruise": _POSITIVE,  # pi_nom's cruise speed
        "crash_margin": {"type": "number", "minimum": 0},  # how far the margin steps down at the wall
    },
}
# The optional Env methods each system offers (a test keeps this true to the classes), and the training key
# that needs each: a recipe that sets the key for a system without the method stops before any job runs.
SYSTEM_HOOKS = {
    "highway": ("hard_reset", "progress"),
    "double_integrator": (),
}
RECIPE_HOOKS = {"progress_weight": "progress(x, u)", "hard_reset_fraction": "hard_reset(n, *, generator)"}


def check_options(options: Mapping | None) -> None:
    """Raise a ValueError naming the ``env:`` key that the named system does not take, or whose value breaks
    its rule in ``SYSTEM_OPTIONS`` (no import of the system needed)."""
    from jsonschema import Draft202012Validator

    options = dict(options or {})
    name = options.pop("system", DEFAULT_SYSTEM)
    if name not in SYSTEMS:
        raise ValueError(f"env.system: unknown system {name!r}; known systems: {sorted(SYSTEMS)}")
    if name not in SYSTEM_OPTIONS:
        raise ValueError(f"env.system: system {name!r} has no SYSTEM_OPTIONS entry in hjcp.systems; add its "
                         "constructor keywords there")
    foreign = sorted(set(options) - set(SYSTEM_OPTIONS[name]))
    if foreign:
        raise ValueError(f"env: {foreign} are not options of system {name!r}; its options are "
                         f"{list(SYSTEM_OPTIONS[name])}")
    for key, value in options.items():
        error = next(iter(Draft202012Validator(SYSTEM_OPTIONS[name][key]).iter_errors(value)), None)
        if error is not None:
            raise ValueError(f"env.{key}: {error.message} (schema rule {error.validator!r}, system {name!r})")


def hook_name(key: str) -> str:
    """The method name behind a ``RECIPE_HOOKS`` key (``progress`` for ``progress_weight``)."""
    return RECIPE_HOOKS[key].partition("(")[0]


def _hook_problems(system: str, offered, settings: Mapping) -> list[str]:
    """One message per training key that ``settings`` turns on although the methods ``offered`` lack its own."""
    return [f"train.{key} needs a system with {signature}; {system!r} has none, so set it to 0 (it is "
            f"{settings[key]!r})"
            for key, signature in RECIPE_HOOKS.items() if settings.get(key) and hook_name(key) not in offered]


def recipe_problems(system: str, recipe: Mapping) -> list[str]:
    """The hook problems of ``recipe`` for the registered ``system``, read from ``SYSTEM_HOOKS`` (no import)."""
    return _hook_problems(system, SYSTEM_HOOKS.get(system, ()), recipe)  # an unknown system: check_options'


def check_env_hooks(env: Env, settings: Mapping) -> None:
    """Raise a ValueError for a training key that ``settings`` turns on although the built ``env`` lacks its
    method (any ``Env``, registered or not)."""
    offered = [hook_name(key) for key in RECIPE_HOOKS if callable(getattr(env, hook_name(key), None))]
    problems = _hook_problems(env.name, offered, settings)
    if problems:
        raise ValueError("; ".join(problems))


def system_class(name: str) -> type:
    if name not in SYSTEMS:
        raise ValueError(f"unknown system {name!r}; known systems: {sorted(SYSTEMS)}")
    module, _, cls = SYSTEMS[name].partition(":")
    return getattr(importlib.import_module(module), cls)


def make_env(options: Mapping | None = None) -> Env:
    """The system a config's ``env:`` mapping names (``system``, default highway), built with its other keys."""
    options = dict(options or {})
    name = options.pop("system", DEFAULT_SYSTEM)
    cls = system_class(name)
    try:
        return cls(**options)
    except TypeError as exc:
        raise ValueError(f"env options {sorted(options)} do not fit system {name!r}: {exc}") from None


def env_spec(env: Env) -> dict:
    """What a checkpoint stores to rebuild ``env`` with ``make_env``: its name and options."""
    return {"system": env.name, **env.options()}
