"""Gymnasium views of the highway task: ``gymnasium.make("hjcp/Highway-v0")`` and a batched vector env.

Both follow the trial rules of ``hjcp.core.rollout.simulate``: an episode is
terminated at the first failure state (``h <= 0``) or on reaching the goal,
whichever comes first, and truncated after the horizon (the spec's
``max_episode_steps``). The reward is the failure margin ``h`` of the next
state, the signal of the HJ safety backup. ``info`` carries it as ``margin``,
with ``violated`` (a failure state was reached), ``success`` (the goal was),
``timeout`` (the horizon ran out first) and ``step`` (controls applied so far).
``render_mode="rgb_array"`` makes ``render()`` return the episode so far as an
image, drawn as Fig. 4 draws a trial (``hjcp.systems.highway.scene``). Resets draw from the paper's initial box with a torch generator
seeded from gymnasium's own ``np_random``, so ``reset(seed=s)`` is reproducible;
``hard_reset_fraction`` (as in ``DDPGConfig``) draws that share of them from
``Highway.hard_reset`` instead, so that a learner on this view sees the starts
hjcp's default recipe trains on.
An initial state that is already a failure (the box allows it; ``simulate``
counts it as a violation) ends the episode, terminated, at its first step.

Importing this module registers both ids::

    import gymnasium, hjcp.systems.highway.gym
    env = gymnasium.make("hjcp/Highway-v0")      # or make("hjcp.systems.highway.gym:hjcp/Highway-v0")

Needs the ``gym`` extra (``pip install -e '.[gym]'``).
"""

from __future__ import annotations

try:
    import gymnasium as gym
    from gymnasium.vector import AutoresetMode
except ImportError as exc:  # one line that names the extra, not a bare ModuleNotFoundError
    raise ImportError("hjcp's gymnasium views need the gym extra: pip install -e '.[gym]' "
                      f"(gymnasium >= 1.1; {exc})") from exc
import numpy as np
import torch

from hjcp.systems.highway import ACTION_DIM, STATE_DIM, Highway
from hjcp.core.sampling import mixed_starts

ENV_ID = "hjcp/Highway-v0"
VECTOR_ENV_ID = "hjcp/HighwayVector-v0"


def _spaces():
    observation = gym.spaces.Box(-np.inf, np.inf, (STATE_DIM,), np.float32)
    action = gym.spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
    return observation, action


def _generator(np_random: np.random.Generator) -> torch.Generator:
    return torch.Generator().manual_seed(int(np_random.integers(2**63 - 1)))


def _checked_share(hard_reset_fraction) -> float:
    """The share, checked against the schema's bound for ``train.hard_reset_fraction``, the one place that states it."""
    from hjcp.core.schema import check_section

    check_section("train", {"hard_reset_fraction": hard_reset_fraction})
    return float(hard_reset_fraction)


def _initial_states(highway: Highway, n: int, generator: torch.Generator, hard_share: float) -> torch.Tensor:
    """``n`` starts from the paper's box, a ``hard_share`` of them from the hard box (no extra draw at 0)."""
    paper = highway.sample_initial(n, generator=generator)
    if not hard_share:
        return paper
    return mixed_starts(paper, highway.hard_reset(n, generator=generator), hard_share, generator)


class HighwayEnv(gym.Env):
    """One trial at a time of ``Highway`` (its keyword arguments, e.g. ``oncoming``, pass through ``make``)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, hard_reset_fraction: float = 0.0, render_mode: str | None = None, **highway_options):
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode {render_mode!r}: HighwayEnv renders {self.metadata['render_modes']} "
                             "or nothing (None)")
        self.render_mode = render_mode
        self.highway = Highway(**highway_options)
        self.hard_reset_fraction = _checked_share(hard_reset_fraction)
        self.observation_space, self.action_space = _spaces()
        self._x: torch.Tensor | None = None
        self._t = 0
        self._generator: torch.Generator | None = None
        self._visited: list[np.ndarray] = []

    def _info(self, h: float, success: bool, violated: bool, timeout: bool) -> dict:
        return {"margin": h, "violated": violated, "success": success, "timeout": timeout, "step": self._t}

    def render(self):
        """The episode so far as an RGB array (``render_mode="rgb_array"``), None without a render mode."""
        if self.render_mode is None:
            return None
        if self._x is None:
            raise RuntimeError("call reset() before render()")
        from hjcp.systems.highway.scene import scene_image

        return scene_image(np.stack(self._visited), self.highway.road, self.highway.goal_y,
                           title=f"step {self._t}")

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None or self._generator is None:
            self._generator = _generator(self.np_random)
        self._x, self._t = _initial_states(self.highway, 1, self._generator, self.hard_reset_fraction), 0
        self._visited = [self._x[0].numpy().copy()]
        h = float(self.highway.margin(self._x)[0])
        self._failed_at_start = h <= 0
        return self._x[0].numpy(), self._info(h, False, h <= 0, False)

    def step(self, action):
        if self._x is None:
            raise RuntimeError("call reset() before step()")
        u = torch.as_tensor(np.asarray(action, dtype=np.float32)).reshape(1, ACTION_DIM)
        self._x = self.highway.step(self._x, u)
        self._t += 1
        self._visited.append(self._x[0].numpy().copy())
        h = float(self.highway.margin(self._x)[0])
        success = h > 0 and not self._failed_at_start and bool(self.highway.reached_goal(self._x)[0])
        violated = h <= 0 or self._failed_at_start
        terminated = violated or success
        truncated = not terminated and self._t >= self.highway.horizon
        return self._x[0].numpy(), h, terminated, truncated, self._info(h, success, violated, truncated)


class HighwayVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` trials stepped as one batch of the torch dynamics; ended trials reset on the next step."""

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 64, hard_reset_fraction: float = 0.0, **highway_options):
        self.highway = Highway(**highway_options)
        self.hard_reset_fraction = _checked_share(hard_reset_fraction)
        self.num_envs = int(num_envs)
        self.single_observation_space, self.single_action_space = _spaces()
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self._x = torch.zeros(self.num_envs, STATE_DIM)
        self._t = torch.zeros(self.num_envs, dtype=torch.long)
        self._ended = torch.zeros(self.num_envs, dtype=torch.bool)
        self._failed_at_start = torch.zeros(self.num_envs, dtype=torch.bool)
        self._generator: torch.Generator | None = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None or self._generator is None:
            self._generator = _generator(self.np_random)
        self._x = _initial_states(self.highway, self.num_envs, self._generator, self.hard_reset_fraction)
        self._t.zero_()
        self._ended.zero_()
        h = self.highway.margin(self._x)
        self._failed_at_start = h <= 0
        none = np.zeros(self.num_envs, bool)
        return self._x.numpy().copy(), {"margin": h.numpy(), "violated": (h <= 0).numpy(), "success": none,
                                        "timeout": none.copy(), "step": self._t.numpy().copy()}

    def step(self, actions):
        u = torch.as_tensor(np.asarray(actions, dtype=np.float32)).reshape(self.num_envs, ACTION_DIM)
        restart = self._ended
        fresh = _initial_states(self.highway, self.num_envs, self._generator, self.hard_reset_fraction)
        x = torch.where(restart[:, None], fresh, self.highway.step(self._x, u))
        self._t = torch.where(restart, 0, self._t + 1)
        h = self.highway.margin(x)
        failed_at_start = self._failed_at_start & ~restart
        self._failed_at_start = torch.where(restart, h <= 0, torch.zeros_like(restart))
        success = (h > 0) & self.highway.reached_goal(x) & ~restart & ~failed_at_start
        terminated = ((h <= 0) | success | failed_at_start) & ~restart
        truncated = ~terminated & ~restart & (self._t >= self.highway.horizon)
        self._x, self._ended = x, terminated | truncated
        reward = torch.where(restart, 0.0, h)
        violated = ((h <= 0) | failed_at_start) & ~restart
        return (x.numpy().copy(), reward.numpy().astype(np.float64), terminated.numpy(), truncated.numpy(),
                {"margin": h.numpy(), "violated": violated.numpy(), "success": success.numpy(),
                 "timeout": truncated.numpy(), "step": self._t.numpy().copy()})


def register() -> None:
    """Register both ids (gymnasium calls this through the ``gymnasium.envs`` entry point)."""
    if ENV_ID not in gym.registry:
        gym.register(ENV_ID, entry_point="hjcp.systems.highway.gym:HighwayEnv",
                     max_episode_steps=Highway().horizon)
    if VECTOR_ENV_ID not in gym.registry:
        gym.register(VECTOR_ENV_ID, vector_entry_point="hjcp.systems.highway.gym:HighwayVectorEnv")


register()
