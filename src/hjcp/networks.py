"""Actor and critic networks for the HJ safety Q-function, with a fixed input map."""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import nn
from torch.nn.utils import skip_init

from hjcp.env import ACTION_DIM, THETA_E, X_E, X_F, X_L, Y_E, Y_F, Y_L

FEATURE_DIM = 16


def state_features(x: torch.Tensor) -> torch.Tensor:
    """The raw state plus the ego-relative positions of both vehicles and (cos, sin) of the heading.

    The failure margin depends on the state through these differences; handing
    them to the network saves it learning the subtraction.
    """
    theta = x[..., THETA_E]
    extra = torch.stack(
        (
            x[..., X_E] - x[..., X_F],
            x[..., Y_E] - x[..., Y_F],
            x[..., X_E] - x[..., X_L],
            x[..., Y_E] - x[..., Y_L],
            torch.cos(theta),
            torch.sin(theta),
        ),
        dim=-1,
    )
    return torch.cat((x, extra), dim=-1)


class Normalizer(nn.Module):
    """Fixed affine map of the features, fitted once on warm-up data and stored with the member."""

    def __init__(self, dim: int = FEATURE_DIM):
        super().__init__()
        self.register_buffer("loc", torch.zeros(dim))
        self.register_buffer("scale", torch.ones(dim))

    @torch.no_grad()
    def fit(self, x: torch.Tensor) -> None:
        f = state_features(x)
        self.loc.copy_(f.mean(0))
        self.scale.copy_(f.std(0).clamp(min=1e-3))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (state_features(x) - self.loc) / self.scale


def mlp(sizes: Sequence[int], generator: torch.Generator | None) -> nn.Sequential:
    """ReLU MLP; weights and biases drawn from ``generator`` with torch's default Linear init law."""
    layers: list[nn.Module] = []
    for i, (fan_in, fan_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        # skip_init leaves torch's global RNG untouched; the draws below come from `generator`.
        linear = skip_init(nn.Linear, fan_in, fan_out)
        bound = 1.0 / math.sqrt(fan_in)
        with torch.no_grad():
            linear.weight.uniform_(-bound, bound, generator=generator)
            linear.bias.uniform_(-bound, bound, generator=generator)
        layers.append(linear)
        if i < len(sizes) - 2:
            layers.append(nn.ReLU(inplace=True))
    return nn.Sequential(*layers)


class Actor(nn.Module):
    """pi_safe(x): tanh output in ``[-1, 1]^2``, the normalised control set."""

    def __init__(self, normalizer: Normalizer, hidden: Sequence[int], generator=None):
        super().__init__()
        self.normalizer = normalizer
        self.net = mlp([FEATURE_DIM, *hidden, ACTION_DIM], generator)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net(self.normalizer(x)))


class Critic(nn.Module):
    """Q(x, u), the discounted HJ safety Q-function."""

    def __init__(self, normalizer: Normalizer, hidden: Sequence[int], generator=None):
        super().__init__()
        self.normalizer = normalizer
        self.net = mlp([FEATURE_DIM + ACTION_DIM, *hidden, 1], generator)

    def forward(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat((self.normalizer(x), u), dim=-1)).squeeze(-1)
