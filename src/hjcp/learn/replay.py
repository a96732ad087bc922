"""Transitions: the parallel environments that collect them, and the replay buffer that serves them to updates."""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import nn

from hjcp.core.protocols import Env
from hjcp.core.sampling import mixed_starts
from hjcp.learn.config import DDPGConfig
from hjcp.systems import check_env_hooks


class Batch(NamedTuple):
    """Transitions as an update reads them: ``(x, u, x')``, and what the update needs of both states, their
    margins ``h`` and their network features (the shared normalizer's map)."""

    x: torch.Tensor
    u: torch.Tensor
    x_next: torch.Tensor
    h: torch.Tensor
    h_next: torch.Tensor
    f: torch.Tensor
    f_next: torch.Tensor


def transitions(env: Env, normalizer: nn.Module, x: torch.Tensor, u: torch.Tensor, x_next: torch.Tensor) -> Batch:
    """``(x, u, x')`` with the margins and features of both states."""
    with torch.no_grad():
        return Batch(x, u, x_next, env.margin(x), env.margin(x_next), normalizer(x), normalizer(x_next))


class ReplayBuffer:
    """A ring buffer of ``Batch`` rows in preallocated tensors.

    The margins and features of a state are computed once, when it is stored, not at each of the
    ``updates_per_step * batch_size / n_envs`` (16 by default) draws of it: every quantity is row by row, so
    they are the same numbers, and an update takes about 3% less time. The features need the fitted normalizer,
    so ``add`` stores none before ``set_normalizer``, which then maps the rows already stored.
    """

    def __init__(self, capacity: int, env: Env, device: torch.device):
        def column(*shape):
            return torch.empty((capacity, *shape), device=device)

        self.env = env
        self.x, self.u, self.x_next = column(env.state_dim), column(env.action_dim), column(env.state_dim)
        self.h, self.h_next = column(), column()
        self.f, self.f_next = column(env.feature_dim), column(env.feature_dim)
        self.normalizer: nn.Module | None = None
        self.capacity, self.size, self.cursor = capacity, 0, 0

    def set_normalizer(self, normalizer: nn.Module) -> None:
        self.normalizer = normalizer
        with torch.no_grad():
            for states, features in ((self.x, self.f), (self.x_next, self.f_next)):
                features[: self.size] = normalizer(states[: self.size])

    def add(self, x: torch.Tensor, u: torch.Tensor, x_next: torch.Tensor) -> None:
        idx = (torch.arange(x.shape[0], device=x.device) + self.cursor) % self.capacity
        self.x[idx], self.u[idx], self.x_next[idx] = x, u, x_next
        with torch.no_grad():
            self.h[idx], self.h_next[idx] = self.env.margin(x), self.env.margin(x_next)
            if self.normalizer is not None:
                self.f[idx], self.f_next[idx] = self.normalizer(x), self.normalizer(x_next)
        self.cursor = (self.cursor + x.shape[0]) % self.capacity
        self.size = min(self.size + x.shape[0], self.capacity)

    def sample(self, batch: int, generator: torch.Generator) -> Batch:
        if self.normalizer is None:
            raise RuntimeError("set_normalizer before the first sample: the stored features are not mapped yet")
        idx = torch.randint(self.size, (batch,), generator=generator, device=generator.device)
        return Batch(*(column.index_select(0, idx) for column in
                       (self.x, self.u, self.x_next, self.h, self.h_next, self.f, self.f_next)))


class Collector:
    """The parallel training environments.

    A ``switching_fraction`` share runs the switching rule (pi_nom unless
    ``V(f(x, pi_nom(x))) - q <= 0``) with ``q`` drawn from ``U[0, switching_threshold_max]``
    at every episode start (``q = 0`` throughout is the paper's rule); the rest run
    pi_safe with Gaussian noise and, with probability ``random_action_prob``, a uniform
    random action. Episodes restart on failure, success or the horizon.
    """

    def __init__(self, env: Env, cfg: DDPGConfig, generator: torch.Generator):
        self.env, self.cfg, self.g = env, cfg, generator
        check_env_hooks(env, {"hard_reset_fraction": cfg.hard_reset_fraction})
        n = cfg.n_envs
        self.x = self._fresh(n)
        self.t = torch.zeros(n, dtype=torch.long, device=self.x.device)
        self.switching = torch.arange(n, device=self.x.device) < round(cfg.switching_fraction * n)
        self.threshold = self._thresholds(n)

    def _thresholds(self, n: int) -> torch.Tensor:
        return self.cfg.switching_threshold_max * torch.rand(n, generator=self.g, device=self.g.device)

    def _fresh(self, n: int) -> torch.Tensor:
        paper = self.env.sample_initial(n, generator=self.g)
        if self.cfg.hard_reset_fraction:
            other, share = self.env.hard_reset(n, generator=self.g), self.cfg.hard_reset_fraction
        else:
            other, share = self.env.training_reset(n, generator=self.g), self.cfg.wide_reset_fraction
        return mixed_starts(paper, other, share, self.g)

    def step(self, actor: nn.Module | None, critic: nn.Module | None) -> tuple[torch.Tensor, ...]:
        x, cfg, g = self.x, self.cfg, self.g
        u_nom = self.env.nominal_action(x)
        random_u = torch.rand(x.shape[0], self.env.action_dim, generator=g, device=x.device) * 2 - 1
        if actor is None:  # warm-up: the switching share drives nominally, the rest at random
            u = torch.where(self.switching[:, None], u_nom, random_u)
        else:
            with torch.no_grad():
                u_safe = actor(x)
                x_pred = self.env.step(x, u_nom)
                f_pred = critic.normalizer(x_pred)
                nominal_ok = critic.from_features(f_pred, actor.from_features(f_pred)) - self.threshold > 0
                noise = cfg.exploration_noise * torch.randn(x.shape[0], self.env.action_dim, generator=g, device=x.device)
                explore = (u_safe + noise).clamp(-1, 1)
                pick_random = torch.rand(x.shape[0], generator=g, device=x.device) < cfg.random_action_prob
                explore = torch.where(pick_random[:, None], random_u, explore)
                u_switch = torch.where(nominal_ok[:, None], u_nom, u_safe)
                u = torch.where(self.switching[:, None], u_switch, explore)
        x_next = self.env.step(x, u)
        self.t += 1
        ended = self.env.is_failure(x_next) | self.env.reached_goal(x_next) | (self.t >= self.env.horizon)
        fresh = self._fresh(x.shape[0])
        self.x = torch.where(ended[:, None], fresh, x_next)
        self.t = torch.where(ended, torch.zeros_like(self.t), self.t)
        self.threshold = torch.where(ended, self._thresholds(x.shape[0]), self.threshold)
        return x, u, x_next
