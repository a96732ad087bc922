"""The adaptive mode run as sequences of trials beside the fixed modes (hjcp.evaluate.adaptive), its job and its
table, on the stage files' tiny members."""

import json
import math

import numpy as np
import pandas as pd
import pytest
import torch

from conftest import STAGE
from hjcp.evaluate.adaptive import COLUMNS, run_sequence, shift_env
from hjcp.pipeline.ensemble_jobs import adaptive_job, closed_loop_job
from hjcp.pipeline.report_jobs import adaptive_table_job
from hjcp.safety.filters import SwitchingFilter
from hjcp.systems.highway import HARD_HIGH, HARD_LOW

SETTINGS = {"step": 0.2, "batch": 10, "trials": 40, "seed": 0}
CLOSED_LOOP = {"trials": 40, "max_iterations": 2, "tolerance": 0.02, "final_trials": 60, "delta": 0.05}


def test_a_shift_replaces_the_systems_options_and_its_initial_law():
    env, sample = shift_env({"system": "highway"}, {"env": {"oncoming": "lateral"}})
    assert env.oncoming == "lateral"
    env, sample = shift_env({"system": "highway"}, {"initial": "hard_reset"})
    x = sample(500, torch.Generator().manual_seed(0))
    assert (x >= torch.tensor(HARD_LOW) - 1e-6).all() and (x <= torch.tensor(HARD_HIGH) + 1e-6).all()
    with pytest.raises(ValueError, match="no hard_reset box"):
        shift_env({"system": "double_integrator"}, {"initial": "hard_reset"})
    with pytest.raises(ValueError, match="is not one of"):
        shift_env({"system": "highway"}, {"initial": "somewhere"})
    with pytest.raises(ValueError, match="oncoming"):
        shift_env({"system": "highway"}, {"env": {"oncoming": "behind"}})


@pytest.fixture(scope="module")
def tested(stage_files):
    """closed_loop_tested files at 0.06 for each tiny member and their ensemble, by the library's own job."""
    L, seeds = stage_files, list(STAGE["seeds"])
    run = {"env": {}, "device": "cpu", "horizon": STAGE["horizon"], "n_cal": STAGE["n_cal"]}
    paths = []
    for s in seeds:
        out = L.owner_quantile(f"member{s}_closed_loop_tested", 0.06)
        closed_loop_job([L.member(s)], [L.calibration(s)], None, [out], seeds=[s], settings=CLOSED_LOOP,
                        mode="closed_loop_tested", **run)
        paths.append(out)
    out = L.owner_quantile("ensemble1-2_closed_loop_tested", 0.06)
    closed_loop_job([L.member(s) for s in seeds], [], L.joint_residuals("1-2"), [out], seeds=seeds,
                    settings=CLOSED_LOOP, mode="closed_loop_tested", **run)
    return paths + [out]


@pytest.fixture(scope="module")
def paper(tmp_path_factory):
    """The paper's quantile files at 0.06 with q_hat = 0, where the tiny members release pi_nom in a third of the
    trials (at their own quantiles they hardly ever do, and a threshold that releases nothing observes nothing)."""
    folder = tmp_path_factory.mktemp("paper")
    paths = []
    for s in STAGE["seeds"]:
        paths.append(folder / f"seed{s}.json")
        paths[-1].write_text(json.dumps({"seed": s, "alpha": 0.06, "n_cal": STAGE["n_cal"], "rank": 1, "q_hat": 0.0}))
    return [str(p) for p in paths]


def _run(stage_files, tested, paper, out, shift_name="none", shift=None):
    L, seeds = stage_files, list(STAGE["seeds"])
    adaptive_job([L.member(s) for s in seeds], [L.calibration(s) for s in seeds], paper, tested,
                 L.joint_residuals("1-2"), out, seeds=seeds, alpha=0.06, settings=SETTINGS, shift_name=shift_name,
                 shift=shift or {}, horizon=STAGE["horizon"], env={}, device="cpu")
    return pd.read_csv(out)


def test_every_controller_and_mode_runs_the_same_trials_and_the_same_seed_gives_the_same_bytes(stage_files, tested,
                                                                                               paper, tmp_path):
    frame = _run(stage_files, tested, paper, tmp_path / "a.csv")
    assert list(frame.columns) == list(COLUMNS)
    modes = {c: list(dict.fromkeys(g["mode"])) for c, g in frame.groupby("controller", sort=False)}
    assert modes == {"member1": ["per_member", "closed_loop_tested", "adaptive"],
                     "member2": ["per_member", "closed_loop_tested", "adaptive"],
                     "ensemble1-2_multiple": ["per_member", "joint", "closed_loop_tested", "adaptive"]}
    for _, g in frame.groupby(["controller", "mode"]):
        assert list(g.trial) == list(range(SETTINGS["trials"]))
    # an error is the scored release state whose score exceeds the threshold in force; no release, no score
    released = frame[frame.released]
    assert frame[~frame.released].score.isna().all() and frame[~frame.released].error.isna().all()
    ensemble_paper = (released.controller == "ensemble1-2_multiple") & (released["mode"] == "per_member")
    threshold = np.where(ensemble_paper, 0.0, released.q)
    assert ((released.score > threshold) == (released.error == 1)).all()
    # the fixed modes keep one threshold; adaptive's moves batch by batch and only between batches
    for (c, m), g in frame.groupby(["controller", "mode"]):
        if m == "adaptive":
            observed = g[g.batch < g.batch.max()].released.any()  # the last batch's errors move no batch
            assert (g.groupby("batch").q.nunique() == 1).all() and (g.q.nunique() > 1) == observed
            assert g.q.iloc[0] == pytest.approx(frame[(frame.controller == c) & (frame["mode"] == (
                "joint" if c.startswith("ensemble") else "per_member"))].q.iloc[0])
        elif not (c.startswith("ensemble") and m == "per_member"):
            assert g.q.nunique() == 1
    assert frame[(frame.controller == "member1") & (frame["mode"] == "adaptive")].released.any()
    _run(stage_files, tested, paper, tmp_path / "b.csv")
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()


def test_the_update_follows_each_batchs_errors(stage_files, tested, paper, tmp_path):
    """Adaptive's threshold after batch k is the one before plus eta (errors - alpha states), eta = step sigma
    with sigma the member's calibration residuals' standard deviation (the ensemble's: 1, its multiplier's unit)."""
    frame = _run(stage_files, tested, paper, tmp_path / "a.csv")
    table = pd.read_csv(stage_files.calibration(1))
    sigma = np.std(table.v_theta - table.v_star)
    for controller, eta in (("member1", SETTINGS["step"] * sigma), ("ensemble1-2_multiple", SETTINGS["step"])):
        g = frame[(frame.controller == controller) & (frame["mode"] == "adaptive")]
        assert g.eta.iloc[0] == pytest.approx(eta)
        by_batch = g.groupby("batch").agg(q=("q", "first"), states=("released", "sum"), errors=("error", "sum"))
        steps = eta * (by_batch.errors - 0.06 * by_batch.states)
        assert np.allclose(by_batch.q, g.q.iloc[0] + np.concatenate([[0.0], np.cumsum(steps)[:-1]]))


def test_a_step_of_zero_is_the_fixed_filter_on_the_same_trials(stage_files):
    """With eta = 0 the batched sequence keeps q_1, and its trials, release states, scores and errors are those of
    the fixed filter at q_1 run in one batch (the same picks: on the CPU a stream drawn in pieces draws the same)."""
    from hjcp.core.seeding import stream
    from hjcp.learn.member import load_member
    from hjcp.systems import make_env

    env = make_env({})
    member = load_member(stage_files.member(1), "cpu")
    x0 = env.sample_initial(40, generator=torch.Generator().manual_seed(5))
    make = lambda q: SwitchingFilter(member, q, env=env)  # noqa: E731
    score = lambda r: np.maximum(0.0, r.max(axis=1)) if r.shape[0] else np.zeros(0)  # noqa: E731
    runs = [run_sequence(env, make, [member], score, x0, q1=0.0, eta=0.0, alpha=0.06, batch=b, pick=stream("t", 0),
                         horizon=STAGE["horizon"]) for b in (10, 40)]
    (t10, rows10), (t40, rows40) = runs
    assert np.all(t10.q == 0.0) and math.isinf(t10.bound)
    assert rows10.released.sum() > 5  # at q = 0 the tiny member releases pi_nom in some trials
    pd.testing.assert_frame_equal(rows10.drop(columns="batch"), rows40.drop(columns="batch"))


def test_the_scores_are_the_bounds_residuals_computed_independently(stage_files):
    """A release state's score is the simultaneous score of the closed-loop modes (one member or scaled
    members), and the paper's ensemble score is positive exactly where some member's own bound fails."""
    from hjcp.evaluate.adaptive import _score_each, _score_scaled, residual_matrix
    from hjcp.learn.member import load_member
    from hjcp.safety.calibration import safe_return
    from hjcp.safety.closed_loop import simultaneous_scores
    from hjcp.systems import make_env

    env = make_env({})
    members = [load_member(stage_files.member(s), "cpu") for s in STAGE["seeds"]]
    x = env.sample_initial(64, generator=torch.Generator().manual_seed(3))
    r = residual_matrix(env, members, x, STAGE["horizon"]).numpy()
    scales = [0.7, 1.3]
    assert np.allclose(_score_scaled(scales)(r), simultaneous_scores(env, members, scales, x, STAGE["horizon"]))
    q = np.array([0.05, 0.2])
    failed = np.zeros(64, dtype=bool)
    for j, m in enumerate(members):  # the bound V_j - q_j above V*_j, member by member
        failed |= (m.value(x) - q[j] > safe_return(env, m, x, m.gamma, STAGE["horizon"])).numpy()
    assert ((_score_each(q)(r) > 0) == failed).all() and 0 < failed.sum() < 64


def test_the_table_sets_adaptive_beside_the_fixed_modes_with_its_bound(stage_files, tested, paper, tmp_path):
    inputs = [tmp_path / "none.csv", tmp_path / "hard_start.csv"]
    _run(stage_files, tested, paper, inputs[0])
    _run(stage_files, tested, paper, inputs[1], "hard_start", {"initial": "hard_reset"})
    adaptive_table_job([str(p) for p in inputs], tmp_path / "adaptive", tmp_path / "fig", alpha=0.06,
                       step=SETTINGS["step"], batch=SETTINGS["batch"], margins={}, trials=SETTINGS["trials"])
    t = pd.read_csv(tmp_path / "adaptive.csv")
    assert list(dict.fromkeys(t["shift"])) == ["none", "hard_start"] and len(t) == 2 * (3 + 3 + 4)
    adaptive = t[t["mode"] == "adaptive"]
    assert adaptive.miscoverage_low.isna().all()
    assert (np.isfinite(adaptive.bound) == (adaptive.release_states > 0)).all() and (adaptive.release_states > 0).any()
    fixed = t[(t["mode"] != "adaptive") & (t.release_states > 0)]
    assert fixed.bound.isna().all() and (fixed.miscoverage_low <= fixed.miscoverage).all()
    paper = t[t["mode"] == "per_member"]
    assert paper.paper_violation_difference.isna().all() and adaptive.paper_violation_difference.notna().all()
    assert (tmp_path / "fig.png").stat().st_size > 1000
    md = (tmp_path / "adaptive.md").read_text()
    assert "## Distribution: hard_start" in md and "(radius " in md
    with pytest.raises(ValueError, match="trials per controller and mode, not 50"):
        adaptive_table_job([str(inputs[0])], tmp_path / "x", tmp_path / "y", alpha=0.06, step=0.2, batch=10,
                           margins={}, trials=50)
