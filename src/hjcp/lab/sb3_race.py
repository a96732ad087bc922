"""Stable-Baselines3's DDPG taught the paper's safety backup, for ``hjcp bench time-to-quality``.

``HJDDPG`` keeps SB3's machinery (one gymnasium env, its replay buffer, one
update per env step, its exploration noise) and changes only what the
comparison must hold equal to hjcp's learner:

- the critic's target is ``hjcp.learn.ddpg.backup_target``: the discounted HJ
  backup on ``h``, with failure next states valued at ``h(x')``. SB3's reward
  and done flags are not used, so a goal or a time limit does not cut the
  backup, as in hjcp;
- the same networks: the system's features under a fixed affine map
  (``FixedFeatures``, fitted once on hjcp's warm-up distribution), then ReLU
  MLPs with a tanh actor;
- the same optimiser (AdamW, with torch's fused kernel where
  ``fused_adamw`` asks for it), learning-rate and discount schedules (by
  update count), gradient step (``ddpg._descend``, with its clipping), actor
  objective (``ddpg.actor_objective``) and actor delay (``policy_delay``) as
  ``DDPGConfig``.

Needs the bench extra: ``pip install -e '.[bench]'``.
"""

from __future__ import annotations

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import DDPG
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.utils import polyak_update
from torch import nn

from hjcp.learn.config import DDPGConfig
from hjcp.learn.replay import Collector
from hjcp.learn.ddpg import (_descend, _gamma, actor_objective, actor_steps, adamw_fused, backup_target,
                             set_learning_rates)
from hjcp.learn.member import DDPGMember, build_networks
from hjcp.learn.networks import Normalizer
from hjcp.core.seeding import stream
from hjcp.core.protocols import Env


class FixedFeatures(BaseFeaturesExtractor):
    """SB3's feature extractor slot filled with an hjcp ``Normalizer`` (buffers only: nothing in it trains)."""

    def __init__(self, observation_space: spaces.Box, normalizer: Normalizer):
        super().__init__(observation_space, normalizer.dim)
        self.normalizer = normalizer

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return self.normalizer(observations)


def fitted_normalizer(env: Env, cfg: DDPGConfig, seed: int) -> Normalizer:
    """A normalizer fitted, as hjcp's learner fits its own, on ``cfg.warmup_steps`` batched warm-up steps."""
    collector = Collector(env, cfg, stream("sb3-warmup", seed))
    states = torch.cat([collector.step(None, None)[0] for _ in range(max(cfg.warmup_steps, 1))])
    normalizer = Normalizer(env.features, env.feature_dim)
    normalizer.fit(states)
    return normalizer


class HJDDPG(DDPG):
    """SB3 DDPG whose ``train`` step is hjcp's: the HJ backup, the progress term and gradient clipping."""

    def __init__(self, *args, hj_env: Env, hj_config: DDPGConfig, **kwargs):
        self.hj_env, self.hj_config = hj_env, hj_config
        super().__init__(*args, **kwargs)

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        cfg, env = self.hj_config, self.hj_env
        self.policy.set_training_mode(True)
        for _ in range(gradient_steps):
            # hjcp's schedules, by update count: they end at cfg.total_updates, as hjcp's do, and stay there.
            update = self._n_updates
            set_learning_rates(cfg, update, self.actor.optimizer, self.critic.optimizer)
            self._n_updates += 1
            data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
            x, u, x_next = data.observations, data.actions, data.next_observations
            with torch.no_grad():
                v_next = self.critic_target.q1_forward(x_next, self.actor_target(x_next)).squeeze(-1)
                y = backup_target(env.margin(x), env.margin(x_next), v_next, _gamma(cfg, update))
            critic_loss = nn.functional.mse_loss(self.critic.q1_forward(x, u).squeeze(-1), y)
            _descend(self.critic.optimizer, list(self.critic.parameters()), critic_loss, cfg.grad_clip)
            if actor_steps(cfg, update):  # hjcp's delayed actor; the soft targets move on every update
                u_safe = self.actor(x)
                actor_loss = actor_objective(env, cfg, x, u_safe, self.critic.q1_forward(x, u_safe).squeeze(-1))
                _descend(self.actor.optimizer, list(self.actor.parameters()), actor_loss, cfg.grad_clip)
            polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
            polyak_update(self.actor.parameters(), self.actor_target.parameters(), self.tau)

    def member(self) -> DDPGMember:
        """The live networks as an hjcp member (shared weights, not a copy), for calibration and filters."""
        actor, critic = build_networks(self.hj_config.hidden_sizes, self.hj_env)
        normalizer = self.actor.features_extractor.normalizer
        actor.normalizer = critic.normalizer = normalizer
        actor.net = self.actor.mu[:-1]  # SB3's mu ends in the tanh that hjcp's Actor applies itself
        critic.net = self.critic.q_networks[0]
        return DDPGMember(actor, critic, self.hj_env, self.gamma)


def check_supported(cfg: DDPGConfig) -> None:
    """What of ``DDPGConfig`` ``HJDDPG`` does not follow, as an error that names the key."""
    if cfg.twin_critics:
        raise ValueError("train.twin_critics: the SB3 side of time-to-quality has one critic; set it to false")
    if cfg.wide_reset_fraction:
        raise ValueError("train.wide_reset_fraction: the SB3 side of time-to-quality resets from the trial box "
                         "and the hard box only; race both learners there with --train '{\"wide_reset_fraction\": 0}'")


def make_sb3(gym_env, env: Env, cfg: DDPGConfig, seed: int) -> HJDDPG:
    """``HJDDPG`` on ``gym_env`` with ``cfg``'s networks, batch, buffer, discount, tau and noise."""
    from stable_baselines3.common.noise import NormalActionNoise

    check_supported(cfg)
    normalizer = fitted_normalizer(env, cfg, seed)
    return HJDDPG(
        "MlpPolicy", gym_env, hj_env=env, hj_config=cfg, learning_rate=cfg.critic_lr,
        buffer_size=cfg.buffer_size, learning_starts=cfg.warmup_steps * cfg.n_envs, batch_size=cfg.batch_size,
        tau=cfg.tau, gamma=cfg.gamma, train_freq=1, gradient_steps=1,
        action_noise=NormalActionNoise(np.zeros(env.action_dim), cfg.exploration_noise * np.ones(env.action_dim)),
        policy_kwargs={"net_arch": list(cfg.hidden_sizes), "optimizer_class": torch.optim.AdamW,
                       "optimizer_kwargs": {"weight_decay": cfg.weight_decay, "fused": adamw_fused(cfg)},
                       "features_extractor_class": FixedFeatures,
                       "features_extractor_kwargs": {"normalizer": normalizer}},
        seed=seed, device="cpu", verbose=0)
