import time

import pytest
import torch

from hjcp.learn.config import DDPGConfig
from hjcp.learn.ddpg import _Learner
from hjcp.learn.replay import transitions
from hjcp.systems.highway import Highway
from hjcp.core.seeding import stream
from hjcp.lab.time_to_quality import run_hjcp

TINY = dict(hidden_sizes=[16, 16], n_envs=8, batch_size=32, total_updates=120, warmup_steps=8, eval_every=40,
            eval_trials=20, log_every=40, probe_states=16, progress_weight=0.1)


class SleepyValidator:
    """Quality rises by 0.25 per call; each call sleeps, which the training clock must not count."""

    columns = ("val_quality", "val_alpha", "val_violation")

    def __init__(self, pause: float):
        self.pause, self.calls = pause, 0

    def __call__(self, member):
        self.calls += 1
        time.sleep(self.pause)
        return {"val_quality": 0.25 * self.calls, "val_alpha": 0.1, "val_violation": 0.0}


def test_hjcp_run_stops_at_the_first_validation_at_target_and_its_clock_skips_validation():
    validator = SleepyValidator(pause=0.4)
    began = time.perf_counter()
    run = run_hjcp(Highway(), DDPGConfig(**TINY), 0, validator, target=0.5)
    wall = time.perf_counter() - began
    assert validator.calls == 2  # 0.25, then 0.5 meets the target: the third validation never runs
    assert run.first is not None and run.first["updates"] == 2 * TINY["eval_every"]
    assert list(run.history.updates) == [40, 80]
    assert run.validating_s >= 0.8
    assert run.train_s <= wall - 0.8 + 0.05
    assert run.first["train_s"] <= run.train_s


def test_hjcp_run_that_never_reaches_reports_its_whole_budget():
    run = run_hjcp(Highway(), DDPGConfig(**TINY), 0, SleepyValidator(pause=0.0), target=2.0)
    assert run.first is None
    assert list(run.history.updates) == [40, 80, 120]
    assert run.updates == TINY["total_updates"]


@pytest.mark.parametrize("policy_delay", [1, 2])
def test_sb3_updates_equal_hjcps_updates_from_the_same_weights_and_batches(policy_delay):
    """Two SB3 train steps and two hjcp learner steps, from equal weights on the same batches, give equal
    weights; with policy_delay 2 the second step moves neither actor, and both sides must agree on that."""
    pytest.importorskip("stable_baselines3")
    from hjcp.systems.highway.gym import HighwayEnv
    from hjcp.lab.sb3_race import make_sb3

    env = Highway()
    # a low clip, so that clipping acts and is compared
    cfg = DDPGConfig(**{**TINY, "grad_clip": 0.5, "policy_delay": policy_delay})
    model = make_sb3(HighwayEnv(), env, cfg, seed=0)
    learner = _Learner(cfg, env, stream("init", 0), torch.device("cpu"))
    learner.fit_normalizer(env.sample_initial(64, generator=stream("t", 1)))
    theirs = model.member()
    learner.actor.normalizer.load_state_dict(theirs.actor.normalizer.state_dict())
    for mine, sb3 in ((learner.actor.net, theirs.actor.net), (learner.critic.net, theirs.critic.net),
                      (learner.actor_target.net, model.actor_target.mu[:-1]),
                      (learner.critic_targets[0].net, model.critic_target.q_networks[0])):
        mine.load_state_dict(sb3.state_dict())
    for module in (learner.actor_target, learner.critic_targets[0]):
        module.normalizer.load_state_dict(learner.actor.normalizer.state_dict())

    g = stream("t", 2)
    batches = []
    for _ in range(2):
        x = env.sample_initial(cfg.batch_size, generator=g)
        u = torch.rand(cfg.batch_size, 2, generator=g) * 2 - 1
        batches.append((x, u, env.step(x, u)))

    def data(batch):
        return type("Data", (), dict(zip(("observations", "actions", "next_observations"), batch)))

    actor_after = []
    for update, batch in enumerate(batches):
        model.replay_buffer.sample = lambda *args, batch=batch, **kwargs: data(batch)
        model.train(gradient_steps=1, batch_size=cfg.batch_size)
        learner.step(transitions(env, learner.actor.normalizer, *batch), update=update)
        actor_after.append(theirs.actor.net[0].weight.detach().clone())

    for mine, sb3 in ((learner.actor.net, theirs.actor.net), (learner.critic.net, theirs.critic.net),
                      (learner.actor_target.net, model.actor_target.mu[:-1])):
        for (name, a), b in zip(mine.state_dict().items(), sb3.state_dict().values()):
            torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6, msg=name)
    moved = (theirs.critic.net[0].weight - model.critic_target.q_networks[0][0].weight).abs().max()
    assert moved > 0  # the steps changed the weights, so equality is not that of two untouched copies
    # the second update steps the actor exactly when 1 % policy_delay == 0
    assert torch.equal(actor_after[0], actor_after[1]) == (policy_delay == 2)


def test_race_refuses_twin_critics_before_any_training(monkeypatch):
    pytest.importorskip("stable_baselines3")
    from hjcp.lab import time_to_quality

    def must_not_train(*args, **kwargs):
        raise AssertionError("hjcp's learner ran before the unsupported key was named")

    monkeypatch.setattr(time_to_quality, "run_hjcp", must_not_train)
    with pytest.raises(ValueError, match="train.twin_critics"):
        time_to_quality.race(Highway(), DDPGConfig(**{**TINY, "twin_critics": True}), 0)
    # SB3 collects from the gym environment, which resets from the trial box and the hard box only
    with pytest.raises(ValueError, match="train.wide_reset_fraction: the SB3 side"):
        time_to_quality.race(Highway(), DDPGConfig(**{**TINY, "wide_reset_fraction": 0.25}), 0)
