"""The protocols every stage meets: ``Env`` (a batched control system), ``Controller`` and ``Member``.

The batched controller protocol is shared by pi_nom, the filters and rollouts.

A controller is told how many trials a batch holds (``reset(n)``) and then, at
every step, is asked for the controls of some of those trials
(``decide(x, rows)``). ``rows`` are the trials' indices in the batch, so a
controller with per-trial state (the ``single`` ensemble strategy) can look it
up while the rollout skips trials that have ended.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple, Protocol, runtime_checkable

if TYPE_CHECKING:  # annotations only: the figure jobs read NOMINAL without paying for torch
    import torch

# Source code of a step on which pi_nom acted; member j (0-based) acts as j.
NOMINAL = -1


class Decision(NamedTuple):
    action: torch.Tensor  # (n, 2) normalised controls
    source: torch.Tensor  # (n,) long: NOMINAL, or the index of the member whose pi_safe acted


@runtime_checkable
class Member(Protocol):
    """A learned safety model: V(x) = Q(x, pi_safe(x)) and pi_safe(x)."""

    def value(self, x: torch.Tensor) -> torch.Tensor: ...

    def action(self, x: torch.Tensor) -> torch.Tensor: ...


class Controller:
    """Base class: subclasses implement ``decide``; ``act`` returns its action."""

    def reset(self, n: int) -> None:
        """Start a new batch of ``n`` trials."""

    def decide(self, x: torch.Tensor, rows: torch.Tensor | None = None) -> Decision:
        raise NotImplementedError

    def act(self, x: torch.Tensor, rows: torch.Tensor | None = None) -> torch.Tensor:
        return self.decide(x, rows).action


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
