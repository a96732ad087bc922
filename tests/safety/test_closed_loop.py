"""Closed-loop calibration: release states, the fixed-point iteration, and its quantile files."""

import json

import numpy as np
import pytest
import torch

from conftest import ColumnMember
from hjcp.core.conformal import conformal_quantile
from hjcp.core.protocols import NOMINAL
from hjcp.core.rollout import ENDED
from hjcp.core.seeding import stream
from hjcp.safety.closed_loop import (ClosedLoopSettings, closed_loop_calibration, closed_loop_quantiles,
                                     pick_release_steps, release_states, simultaneous_scores)
from hjcp.safety.filters import EnsembleFilter, SwitchingFilter
from hjcp.systems.highway import X_F, X_L, Highway


def test_release_steps_are_nominal_and_uniform_per_trial():
    # Trial 0: nominal at steps 1 and 3; trial 1: never; trial 2: nominal at step 0 only, then ended.
    s = torch.tensor([[0, 0, NOMINAL], [NOMINAL, 0, ENDED], [0, 0, ENDED], [NOMINAL, 0, ENDED]])
    picks = []
    for k in range(400):
        trials, steps = pick_release_steps(s, stream("test-release", k))
        assert trials.tolist() == [0, 2]
        assert steps[1].item() == 0
        picks.append(steps[0].item())
    assert set(picks) == {1, 3}
    assert abs(np.mean(np.array(picks) == 1) - 0.5) < 4 * 0.5 / 20  # uniform: within four standard errors


def member(offset=1.0):
    m = ColumnMember(X_L, 0.3, offset=offset)
    m.gamma = 0.95
    return m


def test_release_states_follow_a_nominal_step_where_the_bound_was_positive():
    env = Highway()
    filt = SwitchingFilter(member(), 0.9, env=env)
    x = release_states(env, filt, env.sample_initial(300, generator=stream("test", 1)), stream("test-pick", 1))
    assert x.shape[0] > 30
    assert bool((filt.lower_bounds(x).max(0).values > 0).all())  # the bound that released pi_nom there


def test_simultaneous_scores_are_the_largest_scaled_residual():
    from hjcp.safety.calibration import safe_return

    env = Highway()
    a, b = member(), ColumnMember(X_F, 0.7, offset=-0.2)
    b.gamma = 0.95
    x = env.sample_initial(50, generator=stream("test", 2))
    got = simultaneous_scores(env, [a, b], [1.0, 2.0], x, horizon=30)
    r = torch.stack([a.value(x) - safe_return(env, a, x, a.gamma, 30),
                     (b.value(x) - safe_return(env, b, x, b.gamma, 30)) / 2], dim=1)
    assert np.array_equal(got, r.max(1).values.clamp(min=0).double().numpy())
    assert simultaneous_scores(env, [a], [1.0], x[:0]).shape == (0,)


def _generators(stage, k):
    return stream(f"test-cl-{stage}", k), stream(f"test-cl-{stage}-pick", k)


def test_iterates_rise_monotonically_and_the_final_quantile_is_that_of_the_final_stream():
    env = Highway()
    m = member()
    settings = ClosedLoopSettings(trials=200, max_iterations=5, tolerance=0.05, final_trials=300)
    make = lambda q: SwitchingFilter(m, q, env=env)  # noqa: E731
    result = closed_loop_calibration(env, make, [m], [1.0], 0.1, 0.2, settings, _generators, horizon=30)
    *its, final = result.steps
    assert its[0].q == 0.2 and all(b.q == max(a.q, a.value) for a, b in zip(its, its[1:]))  # q_{k+1} = max(q_k, Q_k)
    assert final.q == max(its[-1].q, its[-1].value)
    rose = [i.value > i.q * (1 + settings.tolerance) for i in its]
    assert result.converged == (not rose[-1]) and all(rose[:-1])  # it stops at the first fixed point
    # The deployed quantile, recomputed independently from the final stream at q_K.
    initial, pick = _generators("final", 0)
    x = release_states(env, make(final.q), env.sample_initial(300, generator=initial), pick)
    assert result.calibration_states == final.states == x.shape[0] > 0
    q = conformal_quantile(simultaneous_scores(env, [m], [1.0], x, 30), 0.1)
    assert final.value == q and result.q_hat == max(final.q, q)
    # The same generators give the same calibration, bit for bit.
    again = closed_loop_calibration(env, make, [m], [1.0], 0.1, 0.2, settings, _generators, horizon=30)
    assert again == result


def test_small_alphas_get_enough_trials_for_a_finite_quantile_and_a_possible_test():
    from hjcp.safety.closed_loop import conformal_trials, test_trials

    assert conformal_trials(0.001) == 2000 and conformal_trials(0.1) == 20
    # (1 - alpha)^n <= delta needs n >= log(delta) / log(1 - alpha): 2995 at alpha 0.001, delta 0.05
    bare = np.log(0.05) / np.log(0.999)
    assert 2994 < bare < 2995 and test_trials(0.001, 0.05) == int(np.ceil(1.5 * bare)) == 4492
    assert 0.999 ** 2995 <= 0.05 < 0.999 ** 2994  # the fewest states that can show coverage >= 0.999


def test_tested_thresholds_stop_at_the_first_that_fails_its_test():
    from scipy import stats

    from hjcp.safety.closed_loop import candidates, tested_calibration

    env = Highway()
    m = member()
    scores = np.linspace(0.0, 3.0, 500)
    qs = candidates(lambda a: conformal_quantile(scores, a), 0.1)
    assert qs == sorted(qs, reverse=True) and len(qs) == 7
    assert qs[3] == conformal_quantile(scores, 0.1)  # the open-loop quantile at alpha itself is a candidate
    settings = ClosedLoopSettings(trials=200, delta=0.05)
    make = lambda q: SwitchingFilter(m, q, env=env)  # noqa: E731
    result = tested_calibration(env, make, [m], [1.0], 0.1, qs, settings, _generators, horizon=30)
    passed = [s for s in result.steps if s.value <= 0.05]
    assert len(passed) == len(result.steps) - (0 if len(result.steps) == len(qs) and result.steps[-1].value <= 0.05
                                               else 1)
    assert result.q_hat == (passed[-1].q if passed else float("inf")) and result.calibration_states is None
    for j, s in enumerate(result.steps):  # each p-value is the exact binomial tail of its own count
        initial, pick = _generators("test", j)
        x = release_states(env, make(s.q), env.sample_initial(200, generator=initial), pick)
        covered = int((simultaneous_scores(env, [m], [1.0], x, 30) <= s.q).sum())
        assert (s.states, s.covered) == (x.shape[0], covered)
        # a threshold whose stream releases nowhere shows nothing of its coverage: p = 1, it does not pass
        expected = stats.binom.sf(covered - 1, x.shape[0], 0.9) if x.shape[0] else 1.0
        assert s.value == pytest.approx(expected)
    # A sequence whose first threshold fails deploys +inf: pi_nom is never released
    hopeless = tested_calibration(env, make, [m], [1.0], 0.1, [0.0], settings, _generators, horizon=30)
    assert hopeless.q_hat == float("inf") and not hopeless.converged


def test_a_tested_threshold_without_release_states_is_not_passed_on_no_evidence():
    from hjcp.safety.closed_loop import tested_calibration

    env = Highway()
    m = member()
    make = lambda q: SwitchingFilter(m, q, env=env)  # noqa: E731
    settings = ClosedLoopSettings(trials=60, delta=0.05)
    # 1e6 releases pi_nom nowhere; 0.0 (released wherever V > 0) comes second and is never reached
    result = tested_calibration(env, make, [m], [1.0], 0.1, [1e6, 0.0], settings, _generators, horizon=30)
    (first,) = result.steps
    assert (first.q, first.states, first.value) == (1e6, 0, 1.0)
    assert result.q_hat == float("inf") and not result.converged  # pi_nom is never released: no unsafe release


def test_a_threshold_that_never_releases_stands():
    env = Highway()
    m = member()
    make = lambda q: SwitchingFilter(m, q, env=env)  # noqa: E731
    result = closed_loop_calibration(env, make, [m], [1.0], 0.1, 50.0, ClosedLoopSettings(trials=50), _generators)
    assert (result.q_hat, result.calibration_states, result.converged) == (50.0, 0, True)
    inf = closed_loop_calibration(env, make, [m], [1.0], 0.1, float("inf"), ClosedLoopSettings(trials=50), _generators)
    assert inf.q_hat == float("inf") and inf.calibration_states == 0


def test_quantile_files_of_a_member_and_an_ensemble_round_trip(tmp_path):
    from hjcp.artifacts import read_ensemble_quantiles
    from hjcp.safety.modes import joint_calibration

    env = Highway()
    a, b = member(), ColumnMember(X_F, 0.7, offset=-0.2)
    b.gamma = 0.95
    settings = ClosedLoopSettings(trials=100, max_iterations=2, final_trials=100)
    one = closed_loop_quantiles(env, {3: a}, [0.1, 0.2], settings, scores=np.linspace(0, 1, 99), horizon=20)
    record = one[0.1]
    assert record["seeds"] == [3] and record["closed_loop"]["steps"][0]["q"] == conformal_quantile(
        np.linspace(0, 1, 99), 0.1)
    path = tmp_path / "alpha0.1.json"
    path.write_text(json.dumps(record))
    assert read_ensemble_quantiles(path, 0.1, [3], "closed_loop") == {3: record["closed_loop"]["multiplier"]}
    from hjcp.safety.modes import residuals

    joint = joint_calibration(residuals(env, [a, b], 200, initial_generator=stream("test-joint", 0),
                                        pick_generator=stream("test-joint-pick", 0), horizon=20))
    both = closed_loop_quantiles(env, {1: a, 2: b}, [0.2], settings, joint=joint, horizon=20)[0.2]
    k = both["closed_loop"]["multiplier"]
    assert both["closed_loop"]["calibration_states"] > 20 and np.isfinite(k)
    assert both["q_hat"] == {"1": pytest.approx(joint.sigma[0] * k), "2": pytest.approx(joint.sigma[1] * k)}
    assert both["closed_loop"]["steps"][0]["q"] == conformal_quantile(joint.scores, 0.2)
    tested = closed_loop_quantiles(env, {1: a, 2: b}, [0.2], settings, mode="closed_loop_tested", joint=joint,
                                   horizon=20)[0.2]
    assert tested["mode"] == "closed_loop_tested" and tested["closed_loop"]["calibration_states"] is None
    assert all("covered" in s for s in tested["closed_loop"]["steps"])
    with pytest.raises(ValueError, match="joint mode's scales"):
        closed_loop_quantiles(env, {1: a, 2: b}, [0.2], settings)


@pytest.mark.parametrize("field, value", [("trials", 0), ("max_iterations", 1.5), ("final_trials", -1),
                                          ("tolerance", 1.0), ("delta", 0.0)])
def test_settings_name_what_is_wrong(field, value):
    with pytest.raises(ValueError, match=field):
        ClosedLoopSettings(**{field: value})


def test_the_ensemble_filter_deploys_sigma_times_the_multiplier():
    env = Highway()
    a, b = member(), ColumnMember(X_F, 0.7, offset=-0.2)
    b.gamma = 0.95
    filt = EnsembleFilter([a, b], [0.5 * 2.0, 0.25 * 2.0], "multiple", env=env)
    assert filt.quantiles == [1.0, 0.5]


def test_candidate_levels_are_the_smallest_open_loop_level_of_each_threshold():
    from hjcp.safety.closed_loop import candidate_levels, candidates

    scores = np.linspace(0.0, 3.0, 500)
    found = candidate_levels(lambda a: conformal_quantile(scores, a), 0.1)
    # 0.1 times 1/8, 1/4, 1/2, 1, 3/2, 2, 3, in millionths; each its own quantile of 500 distinct scores
    assert [level for _, level in found] == [12500, 25000, 50000, 100000, 150000, 200000, 300000]
    assert all(q == conformal_quantile(scores, level / 1e6) for q, level in found)
    assert candidates(lambda a: conformal_quantile(scores, a), 0.1) == [q for q, _ in found]
    # 40 scores, ten of them tied at the top: 0.0125's rank (41) is past them all (an infinite quantile, left
    # out), 0.025 to 0.2 all give 5, kept once under the smallest of those levels, and 0.3 gives 0
    tied = np.array([0.0] * 30 + [5.0] * 10)
    assert candidate_levels(lambda a: conformal_quantile(tied, a), 0.1) == [(5.0, 25000), (0.0, 300000)]


def test_alphas_that_test_the_same_candidate_share_its_stream_and_its_rollouts(monkeypatch):
    from hjcp.safety import closed_loop as cl

    env = Highway()
    m = member()
    scores = np.linspace(0.0, 0.5, 400)
    settings = ClosedLoopSettings(trials=120, delta=0.05)
    rolled = []
    real = cl._scores_at
    monkeypatch.setattr(cl, "_scores_at", lambda *a: rolled.append(a[4]) or real(*a))
    alphas = [0.2, 0.4, 0.8]  # 0.8's candidates are 0.4's at levels 0.1 to 0.8
    kwargs = dict(mode="closed_loop_tested", scores=scores, horizon=30)
    together = closed_loop_quantiles(env, {1: m}, alphas, settings, **kwargs)
    shared = list(rolled)
    rolled.clear()
    alone = {a: closed_loop_quantiles(env, {1: m}, [a], settings, **kwargs)[a] for a in alphas}
    # A job's other alphas change no alpha's calibration, bit for bit: each candidate's stream is its own
    assert json.dumps(together, sort_keys=True) == json.dumps(alone, sort_keys=True)
    tested = [st["q"] for a in alphas for st in together[a]["closed_loop"]["steps"]]
    assert len(rolled) == len(tested) and len(shared) == len(set(tested))  # one rollout per distinct candidate
    assert len(set(tested)) < len(tested)  # and some candidate was tested at two alphas here
    # Each test is still the exact binomial tail of its own alpha on the shared states
    from scipy import stats
    for a in alphas:
        for st in together[a]["closed_loop"]["steps"]:
            assert st["value"] == pytest.approx(stats.binom.sf(st["covered"] - 1, st["states"], 1 - a))


def test_a_tested_candidate_stream_is_keyed_by_its_level_and_its_trials_not_by_alpha():
    from hjcp.safety.closed_loop import test_trials, tested_calibration

    env = Highway()
    m = member()
    make = lambda q: SwitchingFilter(m, q, env=env)  # noqa: E731
    asked = []

    def generators(stage, key):
        asked.append((stage, key))
        return _generators(stage, hash(key) % 1000)

    settings = ClosedLoopSettings(trials=50, delta=0.05)
    tested_calibration(env, make, [m], [1.0], 0.01, [1e6], settings, generators, horizon=30, keys=[1250], cache={})
    # alpha 0.01 needs more than 50 trials for a test that can pass: its stream's key says how many
    assert asked == [("test", (1250, test_trials(0.01, 0.05)))] and test_trials(0.01, 0.05) == 448
