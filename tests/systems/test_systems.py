"""The environment seam (hjcp.systems) and the second system, whose answer is known (hjcp.systems.double_integrator)."""

import inspect
from pathlib import Path

import numpy as np
import pytest
import torch

from hjcp.safety.calibration import calibrate_seeded, safe_return
from hjcp.core.conformal import conformal_quantile, coverage_distribution
from hjcp.learn.config import DDPGConfig
from hjcp.systems.double_integrator import DoubleIntegrator
from hjcp.safety.filters import SwitchingFilter
from hjcp.evaluate.known_answer import has_known_answer, iou, member_report
from hjcp.learn.member import load_member, read_checkpoint, save_member
from hjcp.core.nominal import NominalController
from hjcp.core.protocols import NOMINAL
from hjcp.core.rollout import ENDED, simulate
from hjcp.core.seeding import stream
from hjcp.systems import (KNOWN_ANSWER_SYSTEMS, RECIPE_HOOKS, SCENE_FIGURE_SYSTEMS, SYSTEM_HOOKS, SYSTEM_OPTIONS, SYSTEMS, check_options, env_spec, hook_name, make_env, system_class)
from hjcp.core.protocols import Env
from hjcp.pipeline.train_member import fit

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("name", sorted(SYSTEMS))
def test_every_system_meets_the_protocol(name):
    env = make_env({"system": name})
    assert isinstance(env, Env) and env.name == name
    x = env.sample_initial(7, generator=stream("t", 0))
    assert x.shape == (7, env.state_dim) and len(env.state_names) == env.state_dim
    u = env.nominal_action(x)
    assert u.shape == (7, env.action_dim) and bool((u.abs() <= 1).all())
    assert env.step(x, u).shape == x.shape
    assert env.margin(x).shape == env.reached_goal(x).shape == (7,)
    assert env.features(x).shape == (7, env.feature_dim)
    assert env.training_reset(5, generator=stream("t", 1)).shape == (5, env.state_dim)
    rebuilt = make_env(env_spec(env))  # what a checkpoint stores rebuilds the same system
    assert type(rebuilt) is type(env) and rebuilt.options() == env.options()


def test_registry_tables_agree_with_the_classes():
    for name in SYSTEMS:
        cls = system_class(name)
        keywords = [p for p in inspect.signature(cls).parameters]
        assert list(SYSTEM_OPTIONS[name]) == keywords
        env = cls()
        assert (name in KNOWN_ANSWER_SYSTEMS) == has_known_answer(env)
        assert set(env.options()) == set(keywords)
        offered = {hook_name(key) for key in RECIPE_HOOKS if callable(getattr(env, hook_name(key), None))}
        assert set(SYSTEM_HOOKS[name]) == offered, name
    assert list(SYSTEM_HOOKS) == list(SYSTEMS) == list(SYSTEM_OPTIONS)
    assert set(SCENE_FIGURE_SYSTEMS) <= set(SYSTEMS) and set(KNOWN_ANSWER_SYSTEMS) <= set(SYSTEMS)


def test_each_options_rule_accepts_the_systems_default_and_refuses_a_wrong_type():
    for name in SYSTEMS:
        env = system_class(name)()
        defaults = {k: list(v) if isinstance(v, tuple) else v for k, v in env.options().items()}
        check_options({"system": name, **defaults})  # the class's own defaults pass their rules
        for key in defaults:
            with pytest.raises(ValueError, match=rf"env\.{key}: .* \(schema rule"):
                check_options({"system": name, key: "not a value"})


def test_every_stage_that_builds_a_system_depends_on_every_systems_code():
    """The registry reaches each system by a string, at run time; the code digests must follow that string,
    or a change to a system's dynamics would leave its members and results in place, stale."""
    from hjcp.pipeline.provenance import reached_modules

    modules = {SYSTEMS[name].partition(":")[0] for name in SYSTEMS}
    for entry in ("hjcp.pipeline.train_member", "hjcp.pipeline.jobs:calibrate_job", "hjcp.pipeline.jobs:evaluate_job"):
        assert modules <= set(reached_modules(entry)), entry


def test_bad_env_options_name_the_problem():
    with pytest.raises(ValueError, match="unknown system 'pendulum'"):
        make_env({"system": "pendulum"})
    with pytest.raises(ValueError, match=r"\['oncoming'\] are not options of system 'double_integrator'"):
        check_options({"system": "double_integrator", "oncoming": "front"})
    with pytest.raises(ValueError, match="do not fit system 'double_integrator'"):
        make_env({"system": "double_integrator", "oncoming": "front"})
    check_options({"oncoming": "lateral"})  # highway by default


def test_double_integrator_step_by_hand():
    env = DoubleIntegrator()
    x = torch.tensor([[0.0, 1.0], [1.5, 0.2], [1.9, 0.0]], dtype=torch.float64)
    u = torch.tensor([[-1.0], [3.0], [0.0]], dtype=torch.float64)  # the second is clamped to 1
    nxt = env.step(x, u)
    assert nxt.flatten().tolist() == pytest.approx([0.1 - 0.005, 0.9, 1.5 + 0.02 + 0.005, 0.3, 1.9, 0.0])
    assert env.margin(x).tolist() == pytest.approx([1.0, 0.5, 0.1])  # capped at margin_cap = 1
    assert env.reached_goal(torch.tensor([[1.85, 0.2], [1.85, 0.5], [1.5, 0.0]])).tolist() == [True, False, False]
    assert env.nominal_action(torch.tensor([[0.0, 0.0], [0.0, 0.8], [0.0, 2.0]])).squeeze(1).tolist() == \
        pytest.approx([1.0, 0.4, -1.0])


def _brake_fails(env, x, steps=200):
    """Whether full braking from each state reaches the wall: the best any controller can do."""
    fails = torch.zeros(x.shape[0], dtype=torch.bool)
    for _ in range(steps):
        fails |= env.is_failure(x)
        x = env.step(x, torch.full((x.shape[0], 1), -1.0, dtype=x.dtype))
    return fails


def test_closed_form_safe_set_matches_full_braking():
    env = DoubleIntegrator()
    axes = (torch.linspace(-1.0, 2.0, 121, dtype=torch.float64), torch.linspace(-1.0, 2.5, 141, dtype=torch.float64))
    x = torch.stack(torch.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 2)
    stop = x[:, 0] + x[:, 1].clamp(min=0) ** 2 / 2
    # Away from the boundary, where sampling every dt cannot miss or invent a crossing.
    clear = (stop - env.wall).abs() > 0.02
    assert bool((_brake_fails(env, x)[clear] == ~env.safe(x)[clear]).all())


@pytest.fixture(scope="module")
def grid_value():
    return DoubleIntegrator().value_iteration(0.99, points=121)


def test_value_iteration_invariants(grid_value):
    env = DoubleIntegrator()
    x = env.training_reset(4000, generator=stream("vi", 0)).double()
    v, h = grid_value(x), env.margin(x)
    assert bool((v <= h + 1e-9).all())  # V = (1 - g) h + g min(h, .) <= h
    failed = h <= 0
    assert torch.allclose(v[failed], h[failed], atol=1e-9)
    # Moving away from the wall at least a margin_cap from it stays there for ever: V = margin_cap.
    far = (x[:, 1] <= 0) & (env.wall - x[:, 0] >= env.margin_cap + 0.05)
    assert far.sum() > 100 and torch.allclose(v[far], torch.ones_like(v[far]), atol=1e-6)


def test_value_iteration_is_at_least_a_feasible_policy_return():
    # The plain signed distance: a Lipschitz margin, so that the grid's interpolation error has the bound below
    # (the crash margin's step at the wall would put a jump between two grid points).
    env = DoubleIntegrator(crash_margin=0.0)
    grid_value = env.value_iteration(0.99, points=121)

    class Brake:  # full braking: a feasible policy, so its return bounds the optimal value from below
        gamma = 0.99

        def action(self, x):
            return torch.full((x.shape[0], 1), -1.0, dtype=x.dtype)

        def value(self, x):
            return env.margin(x)  # the tail after the horizon; braking has ended long before

    x = env.training_reset(3000, generator=stream("vi", 1)).double()
    brake = safe_return(env, Brake(), x, 0.99, horizon=300)
    cell = (torch.tensor(env.training_box[1]) - torch.tensor(env.training_box[0])) / 120
    assert bool((grid_value(x) >= brake - 2 * float(cell.max())).all())  # within interpolation error


def test_discounting_gap_shrinks_as_gamma_approaches_one():
    env = DoubleIntegrator(crash_margin=0.0)  # the plain signed distance, whose discounted value is optimistic
    x = env.training_reset(20000, generator=stream("vi", 2)).double()
    truth = env.safe(x)
    gaps = [iou(env.value_iteration(g, points=121)(x) > 0, truth) for g in (0.95, 0.99, 0.999)]
    assert gaps[0] < gaps[1] < gaps[2]


def _grid_filter_violations(env, value, x0):
    """Trials of the paper's q = 0 switching rule on ``value`` with full braking as pi_safe, that fail."""
    x, failed, done = x0, torch.zeros(len(x0), dtype=torch.bool), torch.zeros(len(x0), dtype=torch.bool)
    for _ in range(env.horizon):
        u_nom = env.nominal_action(x)
        release = value(env.step(x, u_nom)) > 0
        x = env.step(x, torch.where(release[:, None], u_nom, -torch.ones_like(u_nom)))
        failed |= env.is_failure(x) & ~done
        done |= env.is_failure(x) | env.reached_goal(x)
    return failed


def test_the_crash_margin_makes_the_exact_value_a_sound_filter():
    """The known answer the members are held to is reachable: with the margin's step at the wall, the exact
    discounted value's zero set is the true safe set (up to the grid), and Algorithm 1 on it at q = 0 fails
    exactly on the trials that start outside the safe set. With the plain signed distance, it fails in all."""
    x0 = DoubleIntegrator().sample_initial(2000, generator=stream("evaluation", 0)).double()
    for crash_margin, gamma in ((1.0, 0.99), (1.0, 0.95), (0.3, 0.99)):
        env = DoubleIntegrator(crash_margin=crash_margin)
        value = env.value_iteration(gamma, points=201)
        x = env.training_reset(20000, generator=stream("vi", 3)).double()
        assert iou(value(x) > 0, env.safe(x)) > 0.98, (crash_margin, gamma)
        assert torch.equal(_grid_filter_violations(env, value, x0), ~env.safe(x0)), (crash_margin, gamma)
    plain = DoubleIntegrator(crash_margin=0.0)
    assert bool(_grid_filter_violations(plain, plain.value_iteration(0.99, points=201), x0).all())


def test_the_crash_margin_steps_down_at_the_wall_only():
    env = DoubleIntegrator(crash_margin=0.5)
    x = torch.tensor([[1.9, 0.0], [2.0, 0.0], [2.1, 1.0], [-3.0, 0.0]], dtype=torch.float64)
    assert env.margin(x).tolist() == pytest.approx([0.1, -0.5, -0.6, 1.0])
    assert env.is_failure(x).tolist() == DoubleIntegrator(crash_margin=0.0).is_failure(x).tolist()
    with pytest.raises(ValueError, match="crash_margin must be >= 0"):
        DoubleIntegrator(crash_margin=-1.0)


def test_member_checkpoint_keeps_its_system(tmp_path):
    env = DoubleIntegrator(wall=3.0)
    cfg = DDPGConfig(hidden_sizes=[16], n_envs=8, batch_size=32, total_updates=20, warmup_steps=10, eval_every=10,
                     log_every=10, probe_states=16)
    from hjcp.learn.ddpg import train

    member = train(cfg, 1, env=env, log=lambda line: None).member
    save_member(tmp_path / "m.pt", member)
    loaded = load_member(tmp_path / "m.pt")
    assert isinstance(loaded.env, DoubleIntegrator) and loaded.env.wall == 3.0
    x = env.sample_initial(50, generator=stream("t", 3))
    assert torch.equal(loaded.value(x), member.value(x))
    assert read_checkpoint(tmp_path / "m.pt")["env"]["system"] == "double_integrator"


@pytest.mark.slow
def test_short_run_end_to_end():
    """A short run shows the pipeline works on the new system, and the guarantee that needs no good member:
    conformal coverage of fresh calibration-like states. It cannot show a good safe set, and does not try."""
    env = DoubleIntegrator()
    cfg = DDPGConfig(hidden_sizes=[32, 32], total_updates=1500, eval_every=500, eval_trials=100,
                     eval_calibration=200, switching_threshold_max=0.3, wide_reset_fraction=0.5, log_every=500)
    member = fit(cfg, 1, env=env, log=lambda line: None).member
    n_cal, alpha = 1000, 0.1
    q_hat = conformal_quantile(calibrate_seeded(env, member, n_cal, 1, horizon=env.horizon).score.to_numpy(), alpha)
    report = member_report(env, member, q_hat, env.value_iteration(member.gamma, points=121), seed=1, alpha=alpha,
                           n_cal=n_cal, n_states=2000, points=100)
    # Lemma 1: coverage given the calibration set is Beta-distributed; a 1e-3 quantile of it is what a correct
    # calibration can still produce, and the fresh-state interval must reach it.
    plausible = coverage_distribution(n_cal, alpha).ppf(1e-3)
    assert report["coverage_own_high"] >= plausible
    assert report["coverage_own_p"] >= 1e-3
    # The IoU with the true safe set, counted here on the same grid from the closed form p + max(v, 0)^2 / (2 a_max)
    # <= wall and the member's own values, independently of the report's code.
    (p_lo, v_lo), (p_hi, v_hi) = env.training_box
    p, v = np.meshgrid(np.linspace(p_lo, p_hi, 100), np.linspace(v_lo, v_hi, 100), indexing="ij")
    truth = p + np.maximum(v, 0.0) ** 2 / (2 * env.a_max) <= env.wall
    grid = torch.tensor(np.stack([p.ravel(), v.ravel()], axis=1), dtype=torch.float32)
    learned = (member.value(grid) > 0).numpy().reshape(truth.shape)
    assert report["iou_true"] == pytest.approx((learned & truth).sum() / (learned | truth).sum(), abs=1e-12)

    x0 = env.sample_initial(500, generator=stream("evaluation", 0))
    nominal = simulate(env, NominalController(env), x0)
    filtered = simulate(env, SwitchingFilter(member, q_hat, env=env), x0, record=True)
    assert nominal.violated.float().mean() > 0.9  # pi_nom alone drives into the wall
    # Algorithm 1 step by step: at every step of every trial pi_safe acted exactly where the bound on pi_nom's next
    # state, V(f(x, pi_nom(x))) - q_hat, was not positive (whether that saves the trial depends on a trained
    # pi_safe, which 1,500 updates do not give; the full config's report measures it).
    acted = filtered.sources != ENDED
    states = filtered.states[:-1][acted]
    released = member.value(env.step(states, env.nominal_action(states))) - q_hat > 0
    assert torch.equal(filtered.sources[acted] == NOMINAL, released)
    assert int(filtered.safe_steps.sum()) == int((~released).sum()) > 0
