import dataclasses
import math
import pickle
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from hjcp.safety.calibration import calibrate, safe_return
from hjcp.learn.config import DDPGConfig
from hjcp.learn.ddpg import backup_target, train
from hjcp.systems.highway import Highway
from hjcp.learn.member import MemberFileError, load_member, save_member
from hjcp.core.seeding import stream

ROOT = Path(__file__).resolve().parents[2]
TINY = dict(hidden_sizes=[32, 32], n_envs=16, batch_size=64, total_updates=400, warmup_steps=40,
            eval_every=200, eval_trials=40, log_every=50, probe_states=64, critic_lr=3e-3)


def test_backup_target_by_hand():
    h_x = torch.tensor([3.0, 1.0, 3.0, 0.5])
    h_next = torch.tensor([2.0, 2.0, -1.0, -0.2])
    v_next = torch.tensor([1.0, 4.0, 5.0, 0.3])
    y = backup_target(h_x, h_next, v_next, gamma=0.9)
    expected = [
        0.1 * 3 + 0.9 * 1.0,  # bootstrap through Q_target
        0.1 * 1 + 0.9 * 1.0,  # min with h(x)
        0.1 * 3 + 0.9 * -1.0,  # x' is a failure: its value is h(x'), not Q_target
        0.1 * 0.5 + 0.9 * -0.2,
    ]
    assert y.tolist() == pytest.approx(expected)


class ConstantMember:
    def __init__(self, u, value=7.0):
        self.u, self.v = torch.tensor(u, dtype=torch.float64), value

    def value(self, x):
        return torch.full(x.shape[:1], self.v, dtype=x.dtype)

    def action(self, x):
        return self.u.expand(x.shape[0], 2)


def reference_v_star(env, member, x, gamma, horizon):
    """The paper's recursion, written as plain recursion over a Python list of states."""
    states, hs = [x], [env.margin(x[None]).item()]
    while hs[-1] > 0 and len(states) <= horizon:
        states.append(env.step(states[-1][None], member.action(states[-1][None]))[0])
        hs.append(env.margin(states[-1][None]).item())

    def v(i):
        if hs[i] <= 0:
            return hs[i]
        if i == horizon:
            return member.value(states[i][None]).item()
        return (1 - gamma) * hs[i] + gamma * min(hs[i], v(i + 1))

    return v(0), len(states) - 1


def test_v_star_recursion_failure_and_horizon():
    env = Highway()
    member = ConstantMember([0.0, 0.0])  # straight at constant speed
    x = torch.tensor(
        [
            [1.0, 6.0, 1.0, 1.0, 2.0, 2.0, math.pi / 2, 1.9, 30.0, 1.0],  # head-on: fails within H
            [0.2, 40.0, 1.0, 1.2, 2.0, 1.0, math.pi / 2, 1.9, -30.0, 1.0],  # clear road: reaches H
            [1.0, 2.3, 1.0, 1.0, 2.0, 2.0, math.pi / 2, 1.9, 30.0, 1.0],  # already failed
        ],
        dtype=torch.float64,
    )
    for horizon in (5, 40):
        got = safe_return(env, member, x, gamma=0.9, horizon=horizon)
        for i in range(3):
            want, length = reference_v_star(env, member, x[i], 0.9, horizon)
            assert got[i].item() == pytest.approx(want, rel=1e-12)
    # head-on: the gap of 4 closes at 0.3 per step and h <= 0 once it is below 0.5: 0.3 t >= 3.5 at t = 12
    _, length = reference_v_star(env, member, x[0], 0.9, 40)
    assert length == 12
    # the failed row's V* is its own margin, and the clear row ends on V_theta
    assert got[2].item() == env.margin(x[2:3]).item()
    _, length = reference_v_star(env, member, x[1], 0.9, 40)
    assert length == 40


def test_calibration_picks_one_visited_state_per_trajectory_reproducibly():
    from conftest import ColumnMember
    from hjcp.systems.highway import X_F
    from hjcp.safety.filters import SwitchingFilter
    from hjcp.core.rollout import simulate

    env = Highway()
    member = ColumnMember(X_F, 0.3, offset=0.5)
    member.gamma = 0.95

    def table():
        return calibrate(env, member, 400, initial_generator=stream("calibration", 9),
                         pick_generator=stream("pick", 9), horizon=30)

    a, b = table(), table()
    assert a.equals(b)
    assert sorted(a.trajectory) == list(range(400))
    # the picked state is the trajectory's state at time t
    x0 = env.sample_initial(400, generator=stream("calibration", 9))
    ref = simulate(env, SwitchingFilter(member, 0.0, env=env), x0, record=True)
    assert bool((torch.tensor(a.t.values) <= ref.steps).all())
    for i in (0, 57, 399):
        t = int(a.t[i])
        assert a.loc[i, "x_e"] == pytest.approx(ref.states[t, i, 3].item())
        assert a.loc[i, "y_e"] == pytest.approx(ref.states[t, i, 4].item())
    # uniform over 0..T: the relative position averages 1/2, and both ends occur
    rel = a.t / ref.steps.numpy().clip(min=1)
    assert abs(rel.mean() - 0.5) < 4 * (1 / math.sqrt(12)) / math.sqrt(400)
    assert (a.t == 0).any() and (a.t == ref.steps.numpy()).any()
    # the member computes in float32; redoing the subtraction in float32 is exact
    f32 = (a.v_theta.astype("float32") - a.v_star.astype("float32")).clip(lower=0)
    assert (a.score.astype("float32") == f32).all()
    # a different pick stream picks other states from the same trajectories
    c = calibrate(env, member, 400, initial_generator=stream("calibration", 9),
                  pick_generator=stream("pick", 10), horizon=30)
    assert not c.t.equals(a.t)


@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("members")
    cfg = DDPGConfig(**TINY)
    runs = []
    for name in ("a", "b"):
        result = train(cfg, seed=3, log=lambda line: None, env=Highway())
        save_member(out / f"{name}.pt", result.member)
        runs.append((result, out / f"{name}.pt"))
    return runs


def test_the_critic_fits_the_backup_where_its_target_is_known():
    """Transitions whose next states all fail have a target that no network enters: the backup is
    (1 - gamma) h(x) + gamma min(h(x), h(x')), computed here by hand. The update's reported loss is the squared
    error against that target, and repeated updates on the batch fit it."""
    from hjcp.learn.ddpg import _Learner
    from hjcp.learn.replay import transitions
    from hjcp.systems.highway import X_E

    env, cfg = Highway(), DDPGConfig(**{**TINY, "hidden_sizes": [32, 32], "tau": 0.0, "grad_clip": 0.0,
                                         "lr_schedule": "constant"})
    learner = _Learner(cfg, env, stream("critic", 1), torch.device("cpu"))
    x = env.sample_initial(64, generator=stream("critic-states", 1))
    learner.fit_normalizer(x)
    x_next = x.clone()
    x_next[:, X_E] = -1 + 0.9 * torch.rand(64, generator=stream("critic-next", 1))  # off the road: h(x') < 0
    u = torch.rand(64, env.action_dim, generator=stream("critic-actions", 1)) * 2 - 1
    batch = transitions(env, learner.actor.normalizer, x, u, x_next)
    h, h_next = env.margin(x), env.margin(x_next)
    assert (h_next < 0).all()
    target = (1 - cfg.gamma) * h + cfg.gamma * torch.minimum(h, h_next)
    first = learner.critic(x, u).detach()
    loss, _ = learner.step(batch, 1)
    assert float(loss.detach()) == pytest.approx(float(((first - target) ** 2).mean()), rel=1e-5)
    for update in range(2, 400):
        learner.step(batch, update)
    fitted = learner.critic(x, u).detach()
    spread = float(((target - target.mean()) ** 2).mean())  # the loss of the best constant
    assert float(((fitted - target) ** 2).mean()) < 1e-3 * spread


def test_a_short_training_s_checkpoint_loads_as_the_member_it_saved(tiny_runs):
    result, path = tiny_runs[0]
    member = load_member(path)
    x = Highway().sample_initial(7, generator=stream("test", 0))
    assert member.value(x).shape == (7,)
    u = member.action(x)
    assert u.shape == (7, 2) and bool((u.abs() <= 1).all())
    assert torch.equal(member.value(x), result.member.value(x))
    assert member.info["seed"] == 3 and member.info["config"]["hidden_sizes"] == [32, 32]


def test_same_seed_gives_identical_tensors_and_bytes(tiny_runs):
    (ra, pa), (rb, pb) = tiny_runs
    for mod in ("actor", "critic"):
        sa = getattr(ra.member, mod).state_dict()
        sb = getattr(rb.member, mod).state_dict()
        assert sa.keys() == sb.keys()
        assert all(torch.equal(sa[k], sb[k]) for k in sa)
    assert ra.history.equals(rb.history)
    assert pa.read_bytes() == pb.read_bytes()


def test_loader_errors_name_file_and_problem(tiny_runs, tmp_path):
    _, good = tiny_runs[0]
    data = good.read_bytes()
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(data[: len(data) // 2])
    with pytest.raises(MemberFileError, match="truncated.pt.*(truncated|corrupt)"):
        load_member(truncated)
    foreign = tmp_path / "foreign.pt"
    torch.save({"state_dict": {"w": torch.zeros(2)}}, foreign)
    with pytest.raises(MemberFileError, match="foreign.pt.*not an hjcp member"):
        load_member(foreign)
    text = tmp_path / "notes.pt"
    text.write_text("hello")
    with pytest.raises(MemberFileError, match="notes.pt.*not an hjcp member"):
        load_member(text)
    with pytest.raises(MemberFileError, match="missing.pt.*no such") as caught:
        load_member(tmp_path / "missing.pt")
    assert "hjcp train --out" in str(caught.value)  # and the fix
    again = pickle.loads(pickle.dumps(caught.value))  # as it crosses a process boundary
    assert (type(again), str(again), again.path) == (MemberFileError, str(caught.value), tmp_path / "missing.pt")


def test_config_fields_and_schema_keys_agree():
    import dataclasses

    from hjcp.core.schema import schema_keys
    from hjcp.learn.config import RUNTIME_FIELDS

    from hjcp.learn.config import VALIDATION_FIELDS

    fields = {f.name for f in dataclasses.fields(DDPGConfig)}
    # every field is a key of a recipe, the validation fields as keys of its validation section
    assert fields - set(RUNTIME_FIELDS) - set(VALIDATION_FIELDS.values()) == schema_keys("train") - {"validation"}
    assert set(VALIDATION_FIELDS.values()) <= fields
    DDPGConfig()  # the defaults pass the schema's bounds
    for bad, where in (({"gamma": 0.0}, "gamma"), ({"batch_size": 0}, "batch_size"), ({"tau": 1.5}, "tau"),
                       ({"eval_alpha": 1.0}, "validation.alpha"), ({"total_updates": 10.0}, "total_updates"),
                       ({"twin_critics": "yes"}, "twin_critics"), ({"lr_schedule": "linear"}, "lr_schedule"),
                       ({"select_by": "best"}, "validation.rule"), ({"eval_every": 0}, "validation.every"),
                       # a field the recipe's rule never reads is still bounded
                       ({"select_by": "curve", "eval_alpha": 5.0}, "validation.alpha")):
        with pytest.raises(ValueError, match=f"train.{where}: .*schema rule"):
            DDPGConfig(**bad)


def test_each_recipe_states_only_what_differs_from_the_defaults():
    """DDPGConfig's defaults are the default recipe; a system's recipe lists the keys it changes, and only those."""
    from hjcp.pipeline.config import load_config

    from hjcp.learn.config import recipe_fields

    defaults = dataclasses.asdict(DDPGConfig())
    for path in ("config.yaml", "configs/double_integrator.yaml"):
        for system, recipe in load_config(ROOT / path)["recipes"].items():
            fields = recipe_fields(recipe)
            assert sorted(k for k, v in fields.items() if defaults[k] == v) == [], (path, system)


def test_unknown_train_key_is_named():
    with pytest.raises(ValueError, match="unknown train config keys \\['learning_rate'\\]"):
        DDPGConfig.from_dict({"learning_rate": 1e-3})
    with pytest.raises(ValueError, match="train.gamma"):
        DDPGConfig(gamma=1.0)


def test_train_member_writes_checkpoint_and_log_with_auto_device(tmp_path):
    from hjcp.pipeline.train_member import train_member

    out = tmp_path / "seed7.pt"
    timing = train_member(7, {**TINY, "total_updates": 100, "eval_every": 50, "device": "auto"}, out,
                          log=lambda line: None)
    history = __import__("pandas").read_csv(tmp_path / "seed7.train.csv")
    assert list(history.columns[:3]) == ["update", "critic_loss", "actor_loss"]
    assert history["update"].tolist() == [50, 100]
    member = load_member(out)
    assert member.info["versions"]["torch"] == str(torch.__version__)
    assert member.info["config"]["device"] in ("cpu", "cuda")
    assert timing["updates_per_s"] > 0


def test_injected_validator_chooses_the_checkpoint_and_the_learner_stands_alone():
    from hjcp.pipeline.provenance import reached_modules

    learner = set(reached_modules("hjcp.learn.ddpg"))
    assert not {"hjcp.safety.calibration", "hjcp.safety.filters", "hjcp.core.rollout"} & learner

    class SecondIsBest:
        columns = ("val_success", "val_violation")
        calls = 0

        def __call__(self, member):
            self.calls += 1
            return {"val_success": 1.0 if self.calls == 2 else 0.5, "val_violation": 0.0}

    cfg = DDPGConfig(**{**TINY, "total_updates": 400, "eval_every": 100, "select_after": 0.0})
    result = train(cfg, 3, log=lambda line: None, validate=SecondIsBest(), env=Highway())
    assert result.selected_update == 200
    assert result.history.dropna(subset=["val_success"])["update"].tolist() == [100, 200, 300, 400]
    last = train(cfg, 3, log=lambda line: None, env=Highway())  # no validator: the last checkpoint
    assert last.selected_update == 400 and "val_success" not in last.history


def _latest(metrics, update):
    return (update,)


@pytest.mark.slow
@pytest.mark.parametrize("select_by", ["success", "curve"])
def test_validations_do_not_touch_training_so_eval_every_leaves_the_last_checkpoint_unchanged(select_by):
    # Validations (calibration and trials on their own streams) must leave the training streams and weights
    # alone: config.yaml's choice of eval_every and select_after then changes only which checkpoint is kept.
    from hjcp.pipeline.train_member import SELECTORS

    env = Highway()
    cfg = DDPGConfig(**{**TINY, "total_updates": 150, "eval_every": 50, "eval_calibration": 30, "eval_trials": 20,
                        "select_after": 0.0, "select_by": select_by})
    once_cfg = DDPGConfig(**{**dataclasses.asdict(cfg), "eval_every": cfg.total_updates})
    curve = {"alphas": (0.06, 0.2), "max_violation": 0.05}  # what select_by: curve judges (success ignores it)
    validate, _ = SELECTORS[select_by](env, cfg, 3, **curve)
    often = train(cfg, 3, env=env, log=lambda line: None, validate=validate, rank=_latest)
    once = train(once_cfg, 3, env=env, log=lambda line: None,
                 validate=SELECTORS[select_by](env, once_cfg, 3, **curve)[0], rank=_latest)
    columns = list(validate.columns)
    assert often.history.dropna(subset=columns[:1])["update"].tolist() == [50, 100, 150]
    assert once.history.dropna(subset=columns[:1])["update"].tolist() == [150]
    for mod in ("actor", "critic"):
        a, b = getattr(often.member, mod).state_dict(), getattr(once.member, mod).state_dict()
        assert all(torch.equal(a[k], b[k]) for k in a)
    assert once.history.iloc[-1][columns].equals(often.history.iloc[-1][columns])


def test_validations_start_at_select_after():
    class Count:
        columns = ("val_success", "val_violation")

        def __call__(self, member):
            return {"val_success": 0.5, "val_violation": 0.0}

    cfg = DDPGConfig(**{**TINY, "total_updates": 150, "eval_every": 40, "select_after": 0.5})
    result = train(cfg, 3, log=lambda line: None, validate=Count(), env=Highway())
    assert result.history.dropna(subset=["val_success"])["update"].tolist() == [80, 120, 150]
    assert result.selected_update == 150  # ties go to the later checkpoint


@pytest.mark.slow
def test_curve_selection_keeps_the_best_validated_quality():
    from hjcp.core.schema import SCHEMA
    from hjcp.pipeline.train_member import SELECTORS, fit

    schema = yaml.safe_load(SCHEMA.read_text())
    assert set(SELECTORS) == set(schema["properties"]["train"]["properties"]["validation"]["properties"]["rule"]["enum"])
    cfg = DDPGConfig(**{**TINY, "total_updates": 150, "eval_every": 50, "eval_calibration": 30, "eval_trials": 20,
                        "select_by": "curve", "select_after": 0.0})
    curve = fit(cfg, 3, log=lambda line: None, env=Highway())
    rows = curve.history.dropna(subset=["val_quality"])
    assert rows["update"].tolist() == [50, 100, 150]
    best = max(rows.itertuples(), key=lambda r: (r.val_quality, -r.val_violation, r.update))
    assert curve.selected_update == best.update
    from hjcp.report.figures.members import training_curves

    axes = training_curves(curve.history, curve.selected_update, 3).axes
    assert axes[3].get_title() == "validation: quality on the alpha curve"
    assert np.array_equal(axes[4].lines[0].get_ydata(), rows.val_alpha.to_numpy(), equal_nan=True)


def test_the_configs_alphas_and_max_violation_are_what_curve_selection_validates(tmp_path, monkeypatch):
    import copy

    from hjcp.pipeline import train_member as training
    from hjcp.pipeline.config import checkpoint_selection, load_config
    from hjcp.pipeline.train_member import fit

    cfg = DDPGConfig(**{**TINY, "total_updates": 100, "eval_every": 50, "eval_calibration": 30, "eval_trials": 20,
                        "select_by": "curve", "select_after": 0.0})
    # One alpha on the grid: every validation's chosen alpha is that one, or none passed the bound.
    rows = fit(cfg, 3, log=lambda line: None, env=Highway(), alphas=[0.2], max_violation=1.0).history
    rows = rows.dropna(subset=["val_quality"])
    assert len(rows) == 2 and (rows.val_alpha == 0.2).all()
    # A bound no alpha meets: the quality is 0 and no alpha is chosen.
    strict = fit(cfg, 3, log=lambda line: None, env=Highway(), alphas=[0.2], max_violation=-1.0).history
    strict = strict.dropna(subset=["val_quality"])
    assert (strict.val_quality == 0).all() and strict.val_alpha.isna().all()

    # The workflow config's keys are those values, for a curve recipe only, and train_member hands them on:
    # the recipe's eval_alphas where it has them (config.yaml's), else the alpha grid.
    config = load_config(ROOT / "config.yaml")
    recipe_alphas = config["recipes"]["highway"]["validation"]["alphas"]
    assert checkpoint_selection(config) == {"alphas": recipe_alphas,
                                            "max_violation": config["quality"]["max_violation"]}
    changed = copy.deepcopy(config)
    changed["alphas"], changed["quality"]["max_violation"] = [0.1, 0.3], 0.02
    assert checkpoint_selection(changed) == {"alphas": recipe_alphas, "max_violation": 0.02}
    changed["train"] = {"validation": {"alphas": None}}
    assert checkpoint_selection(changed) == {"alphas": [0.1, 0.3], "max_violation": 0.02}
    changed["train"] = {"validation": {"rule": "success", "alphas": None}}
    assert checkpoint_selection(changed) == {}
    seen = {}

    def record(cfg, seed, env, log, on_row=None, bar=False, **selection):
        seen.update(selection)
        raise RuntimeError("recorded")

    monkeypatch.setattr(training, "fit", record)
    with pytest.raises(RuntimeError, match="recorded"):
        training.train_member(1, TINY, tmp_path / "m.pt", selection={"alphas": [0.1], "max_violation": 0.02})
    assert seen == {"alphas": [0.1], "max_violation": 0.02}


def test_actor_objective_counts_progress_only_above_the_gate():
    class Flat:  # progress = the first control
        def progress(self, x, u):
            return u[:, 0]

    x = torch.zeros(4, 1)
    u = torch.tensor([[1.0], [2.0], [3.0], [4.0]])
    q = torch.tensor([-1.0, 0.5, 2.0, 3.0])
    from hjcp.learn.ddpg import actor_objective
    everywhere = actor_objective(Flat(), DDPGConfig(progress_weight=0.5), x, u, q)
    gated = actor_objective(Flat(), DDPGConfig(progress_weight=0.5, progress_above=1.0), x, u, q)
    pure = actor_objective(Flat(), DDPGConfig(), x, u, q)
    assert pure.item() == pytest.approx(-4.5 / 4)
    assert everywhere.item() == pytest.approx(-4.5 / 4 - 0.5 * 10 / 4)
    assert gated.item() == pytest.approx(-4.5 / 4 - 0.5 * (3 + 4) / 4)  # only the rows with Q > 1


def test_hard_reset_fraction_sets_the_share_of_resets_from_the_hard_box():
    from hjcp.learn.replay import Collector
    from hjcp.systems.highway import HARD_HIGH, HARD_LOW

    env = Highway()
    low, high = torch.tensor(HARD_LOW), torch.tensor(HARD_HIGH)

    def share_in_box(fraction):
        collector = Collector(env, DDPGConfig(**TINY, hard_reset_fraction=fraction), torch.Generator().manual_seed(0))
        x = collector._fresh(20000)
        return float(((x >= low) & (x <= high)).all(1).double().mean())

    natural = share_in_box(0.0)  # the paper's box alone: the box's volume share, 0.4 * 0.5 * 0.6 * 0.7
    assert natural == pytest.approx(0.4 * 0.5 * 0.6 * 0.7, abs=4 * math.sqrt(0.084 * 0.916 / 20000))
    assert share_in_box(1.0) == 1.0
    expected = 0.25 + 0.75 * 0.084
    assert share_in_box(0.25) == pytest.approx(expected, abs=4 * math.sqrt(expected * (1 - expected) / 20000))


def test_hard_reset_fraction_is_refused_with_the_wide_box_or_a_system_without_one():
    from hjcp.systems.double_integrator import DoubleIntegrator

    with pytest.raises(ValueError, match="wide_reset_fraction and train.hard_reset_fraction are both set"):
        DDPGConfig(wide_reset_fraction=0.5, hard_reset_fraction=0.25)
    with pytest.raises(ValueError, match="hard_reset_fraction"):
        DDPGConfig(hard_reset_fraction=1.5)
    with pytest.raises(ValueError, match="hard_reset_fraction needs a system with hard_reset"):
        train(DDPGConfig(**{**TINY, "progress_weight": 0.0}, hard_reset_fraction=0.25), 1,
              env=DoubleIntegrator(), log=lambda line: None)


def test_fused_adamw_takes_the_same_step_as_the_default_kernel():
    from hjcp.learn.ddpg import _Learner
    from hjcp.learn.replay import transitions

    env = Highway()
    x = env.sample_initial(256, generator=stream("test", 1))
    u = torch.rand(256, env.action_dim, generator=stream("test", 2)) * 2 - 1
    batch = (x, u, env.step(x, u))
    learners = {}
    for fused in (False, True):
        cfg = DDPGConfig(**TINY, fused_adamw=fused)
        learner = _Learner(cfg, env, stream("init", 3), torch.device("cpu"))
        learner.fit_normalizer(x)
        start = [p.detach().clone() for p in learner.online]
        for update in range(3):
            learner.step(transitions(env, learner.actor.normalizer, *batch), update)
        learners[fused] = (learner, start)
    plain, fused = learners[False][0], learners[True][0]
    assert [o.defaults["fused"] for o in (fused.actor_opt, fused.critic_opt)] == [True, True]
    assert [o.defaults["fused"] for o in (plain.actor_opt, plain.critic_opt)] == [None, None]
    moved = max(float((p.detach() - s).abs().max()) for p, s in zip(plain.online, learners[False][1]))
    # Adam's first steps move a weight by about the learning rate (3e-3 for the critic here); a kernel that
    # dropped bias correction or the second moment would differ at that scale, rounding at 1e-7 of it.
    assert moved > 1e-3
    assert all(torch.allclose(p, q, rtol=0, atol=1e-6) for p, q in zip(plain.online, fused.online))


def test_policy_delay_steps_the_actor_on_every_kth_update_only():
    from hjcp.learn.ddpg import _Learner
    from hjcp.learn.replay import transitions

    env = Highway()
    x = env.sample_initial(256, generator=stream("test", 1))
    u = torch.rand(256, env.action_dim, generator=stream("test", 2)) * 2 - 1
    batch = (x, u, env.step(x, u))
    for delay in (1, 3):
        learner = _Learner(DDPGConfig(**TINY, policy_delay=delay), env, stream("init", 3), torch.device("cpu"))
        learner.fit_normalizer(x)
        actor_moved, critic_moved, losses = [], [], []
        for update in range(6):
            actor, critic = ([p.detach().clone() for p in ps] for ps in (learner.actor_params, learner.critic_params))
            losses.append(float(learner.step(transitions(env, learner.actor.normalizer, *batch), update)[1].detach()))
            actor_moved.append(any(not torch.equal(p, q) for p, q in zip(learner.actor_params, actor)))
            critic_moved.append(any(not torch.equal(p, q) for p, q in zip(learner.critic_params, critic)))
        assert critic_moved == [True] * 6
        assert actor_moved == [update % delay == 0 for update in range(6)]
        if delay == 3:  # a skipped update reports the actor's last loss again
            assert losses[1] == losses[2] == losses[0] and losses[4] == losses[5] == losses[3] != losses[0]
    with pytest.raises(ValueError, match="policy_delay"):
        DDPGConfig(policy_delay=0)


def test_replay_buffer_stores_the_margins_and_features_an_update_would_compute():
    from hjcp.learn.replay import ReplayBuffer, transitions
    from hjcp.learn.networks import Normalizer

    env = Highway()
    g = stream("test", 11)
    buffer = ReplayBuffer(100, env, torch.device("cpu"))
    steps = []
    for _ in range(3):  # 90 rows in a ring of 100: the third batch wraps around
        x = env.sample_initial(30, generator=g)
        u = torch.rand(30, env.action_dim, generator=g) * 2 - 1
        steps.append((x, u, env.step(x, u)))
        buffer.add(*steps[-1])
    with pytest.raises(RuntimeError, match="set_normalizer"):
        buffer.sample(8, g)
    normalizer = Normalizer(env.features, env.feature_dim)
    normalizer.fit(buffer.x[: buffer.size])
    buffer.set_normalizer(normalizer)  # maps the rows stored before it
    x = env.sample_initial(30, generator=g)
    u = torch.rand(30, env.action_dim, generator=g) * 2 - 1
    steps.append((x, u, env.step(x, u)))
    buffer.add(*steps[-1])  # overwrites the first 20 rows
    assert (buffer.size, buffer.cursor) == (100, 20)
    x, u, x_next = (torch.cat(parts)[-100:].roll(20, 0) for parts in zip(*steps))  # the ring's order
    expected = transitions(env, normalizer, x, u, x_next)
    for name, stored in zip(expected._fields, (buffer.x, buffer.u, buffer.x_next, buffer.h, buffer.h_next,
                                               buffer.f, buffer.f_next)):
        assert torch.equal(stored, getattr(expected, name)), name
    sample_g, index_g = stream("test", 12), stream("test", 12)
    batch = buffer.sample(16, sample_g)
    idx = torch.randint(100, (16,), generator=index_g)
    for name, value in zip(batch._fields, batch):
        assert torch.equal(value, getattr(expected, name)[idx]), name


def test_mlp_runs_the_layers_of_nn_sequential():
    from torch import nn

    from hjcp.learn.networks import mlp

    net = mlp([16, 32, 32, 2], stream("test", 13))
    reference = nn.Sequential(*net)  # the same modules, run by nn.Sequential's forward
    x = torch.randn(50, 16, generator=stream("test", 14), requires_grad=True)
    ours, theirs = net(x), reference(x)
    assert torch.equal(ours, theirs) and list(net.state_dict()) == list(reference.state_dict())
    grads = torch.autograd.grad(ours.square().sum(), [x, *net.parameters()])
    assert all(torch.equal(a, b) for a, b in
               zip(grads, torch.autograd.grad(theirs.square().sum(), [x, *reference.parameters()])))


@pytest.mark.parametrize("scale", [0.01, 100.0])
def test_gradient_clipping_is_torchs(scale):
    from torch import nn

    from hjcp.learn.ddpg import _clip_grad_norm_

    g = stream("test", 15)
    grads = [scale * torch.randn(shape, generator=g) for shape in ((256, 18), (256,), (1, 256))]
    params = [nn.Parameter(torch.zeros_like(t)) for t in grads]
    for p, t in zip(params, grads):
        p.grad = t.clone()
    nn.utils.clip_grad_norm_(params, 10.0)
    ours = [t.clone() for t in grads]
    _clip_grad_norm_(ours, 10.0)
    assert all(torch.equal(a, p.grad) for a, p in zip(ours, params))
    assert all(torch.equal(a, t) for a, t in zip(ours, grads)) == (scale == 0.01)  # a small norm is left alone
