"""The environment seam: the ``Env`` protocol every system implements, and the registry of systems by name.

A system is one module holding its dynamics, failure margin, nominal
controller, network features and training reset box. The learner, the
calibration, the filters, the rollouts and the workflow reach it only through
``Env``, and build it from a config's ``env:`` mapping with ``make_env``.
Adding a system is one module plus one ``SYSTEMS`` entry (and the schema's
``env.system`` enum, which a test keeps equal to ``SYSTEMS``).
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from typing import TYPE_CHECKING, Protocol, runtime_checkable

# Re-exported: the systems' shared samplers live in hjcp.sampling, which the systems import (they must not
# import this registry, whose strings name them).
from hjcp.sampling import mixed_starts, uniform_box  # noqa: F401

if TYPE_CHECKING:
    import torch

# name -> "module:class"; imported on first use, so that the workflow can name a system without torch.
SYSTEMS = {
    "highway": "hjcp.env:Highway",
    "double_integrator": "hjcp.double_integrator:DoubleIntegrator",
}
DEFAULT_SYSTEM = "highway"
# What the workflow needs to know before it imports a system (tests keep both true to the classes):
# systems with a known answer (safe(x), value_iteration) get the known_answer stage, and
# fig4_env draws highway scenes only.
KNOWN_ANSWER_SYSTEMS = ("double_integrator",)
SCENE_FIGURE_SYSTEMS = ("highway",)
# Each system's constructor keywords, so that a config's env: section is checked before any job runs.
SYSTEM_OPTIONS = {
    "highway": ("oncoming", "dt", "horizon", "goal_y", "collision_radius", "road"),
    "double_integrator": ("dt", "horizon", "wall", "a_max", "goal", "goal_speed", "margin_cap", "v_cruise",
                          "crash_margin"),
}
# The optional Env methods each system offers (a test keeps this true to the classes), and the training key
# that needs each: a recipe that sets the key for a system without the method stops before any job runs.
SYSTEM_HOOKS = {
    "highway": ("hard_reset", "progress"),
    "double_integrator": (),
}
RECIPE_HOOKS = {"progress_weight": "progress(x, u)", "hard_reset_fraction": "hard_reset(n, *, generator)"}


@runtime_checkable
class Env(Protocol):
    """A batched, deterministic control system with a failure margin and a goal.

    Every method takes states of shape ``(..., state_dim)`` and controls of
    shape ``(..., action_dim)`` in ``[-1, 1]^action_dim``, on any device.
    """

    name: str  # its SYSTEMS key
    state_dim: int
    action_dim: int
    state_names: tuple[str, ...]
    feature_dim: int  # width of features(x), the networks' input
    horizon: int  # steps of one trial

    def options(self) -> dict:
        """Constructor keyword arguments; ``type(env)(**env.options())`` rebuilds it."""

    def sample_initial(self, n: int, *, generator: torch.Generator, dtype: torch.dtype = ...) -> torch.Tensor:
        """``n`` trial initial states, on the generator's device (float32 unless ``dtype`` says otherwise)."""

    def training_reset(self, n: int, *, generator: torch.Generator) -> torch.Tensor:
        """``n`` states of the wider box that training may reset to (``train.wide_reset_fraction``)."""

    # Optional (``SYSTEM_HOOKS``; a system without one refuses the training key that needs it, ``RECIPE_HOOKS``):
    # ``hard_reset(n, *, generator)``, states of the system's hardest cases inside the trial box, that training
    # may reset to (``train.hard_reset_fraction``); and ``progress(x, u)``, the task's progress after control u,
    # towards which pi_safe breaks near-ties (``train.progress_weight``). A system whose task has no direction
    # that is safe to favour (the double integrator's goal lies just before its wall) offers none.

    def step(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """The next state; ``u`` is clamped to the control box."""

    def margin(self, x: torch.Tensor) -> torch.Tensor:
        """h(x); the failure set is ``h <= 0``."""

    def is_failure(self, x: torch.Tensor) -> torch.Tensor: ...

    def reached_goal(self, x: torch.Tensor) -> torch.Tensor:
        """Where a trial succeeds, if no failure came first."""

    def nominal_action(self, x: torch.Tensor) -> torch.Tensor:
        """pi_nom(x), the task controller that the filter guards."""

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """The networks' input map, ``(..., feature_dim)``."""


def check_options(options: Mapping | None) -> None:
    """Raise a ValueError naming any ``env:`` key that the named system does not take (no import needed)."""
    options = dict(options or {})
    name = options.pop("system", DEFAULT_SYSTEM)
    if name not in SYSTEMS:
        raise ValueError(f"env.system: unknown system {name!r}; known systems: {sorted(SYSTEMS)}")
    foreign = sorted(set(options) - set(SYSTEM_OPTIONS[name]))
    if foreign:
        raise ValueError(f"env: {foreign} are not options of system {name!r}; its options are "
                         f"{list(SYSTEM_OPTIONS[name])}")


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
