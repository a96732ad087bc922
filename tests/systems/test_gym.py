import numpy as np
import pytest
import torch

gym = pytest.importorskip("gymnasium", reason="the gym extra (gymnasium) is not installed")

from gymnasium.utils.env_checker import check_env  # noqa: E402

import hjcp.systems.highway.gym  # noqa: E402,F401  (registers the ids)
from hjcp.systems.highway import Highway  # noqa: E402
from hjcp.systems.highway import nominal_action  # noqa: E402
from hjcp.core.rollout import simulate  # noqa: E402
from hjcp.core.nominal import NominalController  # noqa: E402


def test_make_passes_gymnasiums_env_checker_with_its_render_check():
    env = gym.make("hjcp/Highway-v0", render_mode="rgb_array")
    check_env(env.unwrapped)
    assert env.spec.max_episode_steps == Highway().horizon
    from hjcp.systems.highway.gym import HighwayEnv

    with pytest.raises(ValueError, match="render_mode 'ansi'"):
        HighwayEnv(render_mode="ansi")


def test_render_draws_the_episode_so_far_and_without_a_mode_returns_none():
    env = gym.make("hjcp/Highway-v0", render_mode="rgb_array").unwrapped
    env.reset(seed=5)
    first = env.render()
    assert first.dtype == np.uint8 and first.ndim == 3 and first.shape[2] == 3
    assert first.std() > 10  # not a blank canvas: road, vehicles and the goal line are drawn
    for _ in range(15):
        env.step(np.array([0.5, 0.0], dtype=np.float32))
    later = env.render()
    assert later.shape == first.shape and not np.array_equal(later, first)  # the paths and the ego moved
    plain = gym.make("hjcp/Highway-v0").unwrapped
    plain.reset(seed=5)
    assert plain.render() is None


def test_info_carries_the_outcome_and_the_step():
    env = gym.make("hjcp/Highway-v0").unwrapped
    _, info = env.reset(seed=2)
    assert info == {"margin": info["margin"], "violated": False, "success": False, "timeout": False, "step": 0}
    for seed in range(12):
        obs, info = env.reset(seed=seed)
        out = simulate(Highway(), NominalController(Highway()), env._x.clone())
        done = False
        while not done:
            x = torch.as_tensor(obs).view(1, 10)
            obs, _, terminated, truncated, info = env.step(nominal_action(x)[0].numpy())
            done = terminated or truncated
        # the last info says what simulate counts for the same trial
        assert info["violated"] == bool(out.violated[0]) and info["success"] == bool(out.success[0])
        assert info["timeout"] == bool(out.timed_out[0]) and info["step"] == max(int(out.steps[0]), 1)


def test_seeded_resets_are_reproducible_and_seeds_differ():
    env = gym.make("hjcp/Highway-v0")
    a, _ = env.reset(seed=7)
    b, _ = env.reset(seed=7)
    c, _ = env.reset(seed=8)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def run_nominal(env, seed):
    obs, info = env.reset(seed=seed)
    steps, margins = 0, [info["margin"]]
    while True:
        x = torch.as_tensor(obs).view(1, 10)
        obs, reward, terminated, truncated, info = env.step(nominal_action(x)[0].numpy())
        steps += 1
        margins.append(info["margin"])
        assert reward == info["margin"]
        if terminated or truncated:
            return terminated, truncated, info["success"], steps, obs, min(margins)


def test_episodes_follow_the_trial_rules_of_simulate():
    env = gym.make("hjcp/Highway-v0").unwrapped
    for seed in range(12):
        terminated, truncated, success, steps, obs, margin_min = run_nominal(env, seed)
        # the same initial state through the library's rollout gives the same outcome and length
        env.reset(seed=seed)
        x0 = env._x.clone()
        out = simulate(Highway(), NominalController(Highway()), x0)
        assert bool(out.violated[0]) == (terminated and not success)
        assert bool(out.success[0]) == success
        assert bool(out.timed_out[0]) == truncated
        assert max(int(out.steps[0]), 1) == steps
        assert margin_min == pytest.approx(float(out.margin_min[0]), abs=1e-6)


def test_vector_env_batches_the_same_dynamics_and_resets_on_the_next_step():
    venv = gym.make_vec("hjcp/HighwayVector-v0", num_envs=16, vectorization_mode="vector_entry_point")
    obs, info = venv.reset(seed=3)
    assert obs.shape == (16, 10) and info["margin"].shape == (16,)
    env = Highway()
    ended = np.zeros(16, bool)
    for _ in range(250):
        x = torch.as_tensor(obs)
        actions = nominal_action(x).numpy()
        expected = env.step(x, torch.as_tensor(actions)).numpy()
        obs, reward, terminated, truncated, info = venv.step(actions)
        live = ~ended
        assert np.allclose(obs[live], expected[live], atol=1e-6)
        assert np.array_equal(reward[ended], np.zeros(ended.sum()))  # a reset step earns nothing
        assert not (terminated & truncated).any()
        ended = terminated | truncated
    assert venv.single_action_space.shape == (2,)


def test_hard_reset_fraction_draws_that_share_of_starts_from_the_hard_box_and_nothing_extra_at_zero():
    from hjcp.systems.highway import HARD_HIGH, HARD_LOW, INITIAL_HIGH, INITIAL_LOW

    low, high = torch.tensor(HARD_LOW), torch.tensor(HARD_HIGH)
    volume_share = ((high - low) / (torch.tensor(INITIAL_HIGH) - torch.tensor(INITIAL_LOW))).prod().item()
    plain, zero = gym.make("hjcp/Highway-v0"), gym.make("hjcp/Highway-v0", hard_reset_fraction=0.0)
    assert all(np.array_equal(plain.reset(seed=s)[0], zero.reset(seed=s)[0]) for s in range(5))

    vector = gym.make_vec("hjcp/HighwayVector-v0", num_envs=4000, hard_reset_fraction=0.5)
    obs, _ = vector.reset(seed=3)
    in_hard = ((torch.as_tensor(obs) >= low) & (torch.as_tensor(obs) <= high)).all(dim=1).float().mean().item()
    # Half the starts are hard ones; of the other half, the paper box's uniform starts land in the
    # hard box at its volume share. The tolerance is four binomial standard deviations.
    expected = 0.5 + 0.5 * volume_share
    assert abs(in_hard - expected) < 4 * (expected * (1 - expected) / 4000) ** 0.5

    with pytest.raises(ValueError, match="hard_reset_fraction: 1.5 is greater than the maximum of 1"):
        gym.make("hjcp/Highway-v0", hard_reset_fraction=1.5)
