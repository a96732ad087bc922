"""The batched controller protocol shared by pi_nom, the filters and rollouts.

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
