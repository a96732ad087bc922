"""The adaptive mode's update: its long-run bound on synthetic score sequences, checked deterministically, and its
reduction to the fixed quantile when the step is zero."""

import numpy as np
import pytest

from hjcp.core.conformal import conformal_quantile
from hjcp.safety.adaptive import AdaptiveSettings, long_run_bound, running_miscoverage, track, update

ALPHA = 0.1


def _iid(batch=40, b=5.0):
    rng = np.random.default_rng(0)
    return lambda k, q: rng.uniform(0, b, batch)


def _drift(batch=40, b=5.0):
    """Scores whose law slides from [0, 1] up to [b - 1, b] over the sequence."""
    rng = np.random.default_rng(1)
    return lambda k, q: np.minimum(b, rng.uniform(0, 1, batch) + (b - 1) * min(1.0, k / 200))


def _adversary(batch=40, b=5.0):
    """Reads the threshold and answers with scores just above it while it can (every state an error), and with
    zeros once it exceeds b - 0.5 (none an error): the sequence that drives q hardest."""
    return lambda k, q: np.full(batch, min(b, max(0.0, q) + 0.25)) if q < b - 0.5 else np.zeros(batch)


def _release_counts(batch=40, b=5.0):
    """Batches of changing size (some empty), as trials without a nominal step give no release state."""
    rng = np.random.default_rng(2)
    return lambda k, q: rng.uniform(0, b, int(rng.integers(0, batch + 1)))


@pytest.mark.parametrize("make", [_iid, _drift, _adversary, _release_counts])
@pytest.mark.parametrize("eta", [0.002, 0.02, 0.5])
def test_long_run_miscoverage_within_the_bound(make, eta):
    b, batches = 5.0, 400
    t = track(make(b=b), batches, q1=1.0, eta=eta, alpha=ALPHA)
    n = int(t.states.sum())
    radius = long_run_bound(b, eta, int(t.states.max()), n)
    assert abs(t.miscoverage - ALPHA) <= radius + 1e-12
    assert abs(t.miscoverage - ALPHA) <= t.bound + 1e-12  # the radius the run reports, from what it observed
    # The telescoping identity behind it, exactly: q_{K+1} - q_1 = eta (E - alpha N)
    assert t.q[-1] - t.q[0] == pytest.approx(eta * (t.errors.sum() - ALPHA * n))
    # and the iterate's range
    assert t.q.min() >= -eta * ALPHA * t.states.max() - 1e-12
    assert t.q.max() <= b + eta * (1 - ALPHA) * t.states.max() + 1e-12
    assert t.bound <= radius + 1e-12  # B and L are observed (of q_1 and the scores seen), within [0, b]


@pytest.mark.parametrize("q1", [-3.0, 0.0, 12.0])
def test_the_bound_holds_from_any_start_with_the_observed_range(q1):
    """A start outside the scores' range widens the range the radius takes (L = min(q_1, scores),
    B = max(q_1, scores)); the adversary then drives the threshold hardest."""
    for make in (_iid, _adversary, _drift):
        t = track(make(), 300, q1=q1, eta=0.05, alpha=ALPHA)
        assert abs(t.miscoverage - ALPHA) <= t.bound + 1e-12
        assert t.q.min() >= min(q1, t.score_min) - 0.05 * ALPHA * t.states.max() - 1e-12


def test_the_bound_is_tight_enough_to_matter():
    """Against the adversary the miscoverage is far from alpha with a tiny step and close with a large one,
    inside the bound each time: the bound is what separates them, not slack."""
    far = track(_adversary(), 100, q1=0.0, eta=0.001, alpha=ALPHA)
    near = track(_adversary(), 400, q1=0.0, eta=0.5, alpha=ALPHA)
    assert far.miscoverage > 0.9  # the threshold never got above the adversary's scores
    assert abs(near.miscoverage - ALPHA) < 0.05
    assert abs(near.miscoverage - ALPHA) <= near.bound


def test_step_zero_is_the_fixed_quantile():
    rng = np.random.default_rng(3)
    calibration = rng.exponential(1.0, 999)
    q_hat = conformal_quantile(calibration, ALPHA)
    fresh = rng.exponential(1.0, (200, 50))
    t = track(lambda k, q: fresh[k], 200, q1=q_hat, eta=0.0, alpha=ALPHA)
    assert np.all(t.q == q_hat)
    assert int(t.errors.sum()) == int((fresh > q_hat).sum())
    assert t.bound == float("inf")  # no step, no long-run statement: a fixed quantile's guarantee is Lemma 1's


def test_feedback_enters_one_batch_late():
    """Batch k runs at the threshold that batches 0..k-1 gave; its own errors first move batch k + 1's."""
    seen = []

    def observe(k, q):
        seen.append(q)
        return np.array([10.0, 10.0]) if k == 0 else np.array([])

    t = track(observe, 3, q1=1.0, eta=0.5, alpha=ALPHA)
    assert seen == [1.0, update(1.0, 2, 2, 0.5, ALPHA), update(1.0, 2, 2, 0.5, ALPHA)]
    assert list(t.q) == [1.0, 1.0 + 0.5 * (2 - 0.2), 1.0 + 0.5 * (2 - 0.2), 1.0 + 0.5 * (2 - 0.2)]


def test_running_miscoverage_counts_states_not_batches():
    assert np.allclose(running_miscoverage([2, 0, 8], [2, 0, 0]), [1.0, 1.0, 0.2])
    assert np.isnan(running_miscoverage([0, 1], [0, 1])[0])


@pytest.mark.parametrize("kwargs, message", [
    ({"step": -0.1}, "step must be a finite number >= 0"),
    ({"step": float("inf")}, "step must be a finite number >= 0"),
    ({"batch": 0}, "batch must be a positive integer"),
    ({"trials": 130, "batch": 50}, "must be a multiple of batch"),
])
def test_settings_refuse_bad_values(kwargs, message):
    with pytest.raises(ValueError, match=message):
        AdaptiveSettings(**kwargs)


def test_track_refuses_bad_alpha_step_start_and_scores():
    with pytest.raises(ValueError, match="alpha must be in"):
        track(lambda k, q: np.zeros(1), 1, 0.0, 0.1, 1.0)
    with pytest.raises(ValueError, match="eta must be"):
        track(lambda k, q: np.zeros(1), 1, 0.0, -1.0, 0.1)
    with pytest.raises(ValueError, match="eta must be"):
        track(lambda k, q: np.zeros(1), 1, 0.0, float("inf"), 0.1)
    with pytest.raises(ValueError, match="must be finite to be updated"):
        track(lambda k, q: np.zeros(1), 1, float("inf"), 0.1, 0.1)
    # a NaN score would count as a state but never as an error, and hide from B: refused
    with pytest.raises(ValueError, match="batch 1: a score is not finite"):
        track(lambda k, q: np.array([0.5, np.nan if k else 0.1]), 3, 1.0, 0.1, 0.1)
    # a threshold that never moves may be infinite (pi_nom never released, nothing scored)
    assert np.all(track(lambda k, q: np.zeros(0), 2, float("inf"), 0.0, 0.1).q == float("inf"))
