"""Actor and critic networks for the HJ safety Q-function, with a fixed input map from the system's features."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import torch
from torch import nn
from torch.nn import functional as F


class Normalizer(nn.Module):
    """The system's features under a fixed affine map, fitted once on warm-up data and stored with the member."""

    def __init__(self, features: Callable[[torch.Tensor], torch.Tensor], dim: int):
        super().__init__()
        self.features = features
        self.dim = int(dim)
        self.register_buffer("loc", torch.zeros(dim))
        self.register_buffer("scale", torch.ones(dim))

    @torch.no_grad()
    def fit(self, x: torch.Tensor) -> None:
        f = self.features(x)
        self.loc.copy_(f.mean(0))
        self.scale.copy_(f.std(0).clamp(min=1e-3))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (self.features(x) - self.loc) / self.scale


def _uninitialised_linear(fan_in: int, fan_out: int) -> nn.Linear:
    """An ``nn.Linear`` whose weights are left unset: torch's own init would draw from the global RNG, and
    ``torch.nn.utils.skip_init`` costs a job about 0.3 s on its first call (it imports sympy)."""
    linear = nn.Linear(fan_in, fan_out, device="meta")
    linear.weight = nn.Parameter(torch.empty(fan_out, fan_in))
    linear.bias = nn.Parameter(torch.empty(fan_out))
    return linear


class MLP(nn.Sequential):
    """Linear and in-place ReLU layers, run in order by one ``forward``.

    The same operations as ``nn.Sequential``'s ``forward``, and the same ``state_dict``, without a module call
    per layer: that dispatch costs about 60 us of a 0.55 ms actor pass on 256 states, and training makes
    about five such passes per update.
    """

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for layer in self:
            if isinstance(layer, nn.Linear):
                x = F.linear(x, layer.weight, layer.bias)
            elif isinstance(layer, nn.ReLU):
                x = torch.relu_(x) if layer.inplace else torch.relu(x)
            else:
                x = layer(x)
        return x


def mlp(sizes: Sequence[int], generator: torch.Generator | None) -> MLP:
    """ReLU MLP; weights and biases drawn from ``generator`` with torch's default Linear init law."""
    layers: list[nn.Module] = []
    for i, (fan_in, fan_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        linear = _uninitialised_linear(fan_in, fan_out)
        bound = 1.0 / math.sqrt(fan_in)
        with torch.no_grad():
            linear.weight.uniform_(-bound, bound, generator=generator)
            linear.bias.uniform_(-bound, bound, generator=generator)
        layers.append(linear)
        if i < len(sizes) - 2:
            layers.append(nn.ReLU(inplace=True))
    return MLP(*layers)


class Actor(nn.Module):
    """pi_safe(x): tanh output in ``[-1, 1]^action_dim``, the normalised control set."""

    def __init__(self, normalizer: Normalizer, hidden: Sequence[int], action_dim: int, generator=None):
        super().__init__()
        self.normalizer = normalizer
        self.net = mlp([normalizer.dim, *hidden, action_dim], generator)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.from_features(self.normalizer(x))

    def from_features(self, features: torch.Tensor) -> torch.Tensor:
        """pi_safe on states already passed through ``normalizer``: a caller that feeds one batch to several
        networks sharing the map computes it once."""
        return torch.tanh(self.net(features))


class Critic(nn.Module):
    """Q(x, u), the discounted HJ safety Q-function."""

    def __init__(self, normalizer: Normalizer, hidden: Sequence[int], action_dim: int, generator=None):
        super().__init__()
        self.normalizer = normalizer
        self.net = mlp([normalizer.dim + action_dim, *hidden, 1], generator)

    def forward(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        return self.from_features(self.normalizer(x), u)

    def from_features(self, features: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """Q on states already passed through ``normalizer`` (see ``Actor.from_features``)."""
        return self.net(torch.cat((features, u), dim=-1)).squeeze(-1)
