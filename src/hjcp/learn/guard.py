"""The divergence guard: training stops, naming the cause, when a loss, a weight or V leaves its finite range."""

from __future__ import annotations

import math

import torch
from torch import nn


class TrainingDivergedError(RuntimeError):
    """Training stopped because a loss, a weight or V left its finite, margin-derived range."""


# A correct V is a discounted minimum of margins, so it lies within the range of h; the guard
# allows this many times the largest |h| seen in the warm-up data before it calls training diverged.
DIVERGENCE_FACTOR = 10.0


class DivergenceGuard:
    """Stops training as soon as a loss, a weight or V on the probe states is non-finite or out of bounds.

    With ``B = DIVERGENCE_FACTOR * max |h|`` over the warm-up transitions:
    ``|V| <= B``, ``|actor loss| <= B`` (it is ``-mean Q``) and the critic loss
    ``<= critics * (2B)^2`` (a squared error between two values within ``B``).
    """

    def __init__(self, seed: int, margins: torch.Tensor, critics: int = 1):
        self.seed = int(seed)
        self.value_bound = DIVERGENCE_FACTOR * max(float(margins.abs().max()), 1.0)
        self.loss_bounds = {"critic loss": critics * (2 * self.value_bound) ** 2, "actor loss": self.value_bound}

    def _fail(self, update: int, quantity: str, value: float, bound: float) -> None:
        raise TrainingDivergedError(
            f"member {self.seed}: training diverged at update {update}: {quantity} = {value:.4g} "
            f"(finite and within {bound:.4g} expected); no checkpoint was written. "
            "Lower train.critic_lr or train.actor_lr, or raise train.grad_clip")

    def losses(self, update: int, critic_loss: torch.Tensor, actor_loss: torch.Tensor) -> None:
        for (name, bound), loss in zip(self.loss_bounds.items(), (critic_loss, actor_loss)):
            value = float(loss.detach())
            if not abs(value) <= bound:  # NaN fails too
                self._fail(update, name, value, bound)

    def weights(self, update: int, networks: dict[str, nn.Module]) -> None:
        for label, net in networks.items():
            for name, param in net.named_parameters():
                bad = int((~torch.isfinite(param)).sum())
                if bad:
                    self._fail(update, f"{label} weight {name} ({bad} non-finite entries)", float("nan"), math.inf)

    def values(self, update: int, v: torch.Tensor) -> None:
        worst = float(v.abs().max()) if v.numel() else 0.0
        if not worst <= self.value_bound:
            self._fail(update, "max |V| on the probe states", worst, self.value_bound)
