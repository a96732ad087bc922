import numpy as np
import pytest
import torch

from conftest import ColumnMember
from hjcp.conformal import conformal_quantile
from hjcp.ensemble_calibration import MODES, joint_calibration, residuals
from hjcp.env import X_F, X_L, Highway
from hjcp.seeding import stream


def test_joint_scales_and_scores_by_hand():
    r = torch.tensor([[1.0, 2.0], [3.0, 4.0], [0.0, 10.0], [2.0, -2.0]])
    j = joint_calibration(r, 0.5)
    assert j.sigma.tolist() == [1.0, 1.0]  # std of (1, 3) and of (2, 4), with ddof 0
    assert j.scores.tolist() == [10.0, 2.0]
    assert j.quantiles(0.5) == [10.0, 10.0]  # rank ceil(3 * 0.5) = 2 of (2, 10)
    with pytest.raises(ValueError, match="both splits"):
        joint_calibration(r[:1], 0.5)


def test_modes_give_one_quantile_per_member():
    scores = [np.arange(100.0), np.arange(100.0) * 2]
    assert MODES["per_member"](scores, None, 0.1) == [conformal_quantile(s, 0.1) for s in scores]
    assert MODES["bonferroni"](scores, None, 0.1) == [conformal_quantile(s, 0.05) for s in scores]
    with pytest.raises(ValueError, match="joint mode needs"):
        MODES["joint"](scores, None, 0.1)


def test_joint_bounds_hold_simultaneously_where_per_member_ones_do_not():
    """Five members with independent residuals of different scales: by simulation, the joint mode covers all five
    bounds at once with probability >= 1 - alpha; the per-member mode only about (1 - alpha)^5."""
    rng = np.random.default_rng(1)
    scales = np.array([0.5, 1.0, 2.0, 1.0, 3.0])
    alpha, n_cal, n_test, reps = 0.1, 400, 200, 300
    joint_hits = per_member_hits = 0
    for _ in range(reps):
        r = rng.normal(size=(n_cal, 5)) * scales
        test = rng.normal(size=(n_test, 5)) * scales
        joint = joint_calibration(torch.as_tensor(r))
        q_joint = np.array(MODES["joint"](None, joint, alpha))
        scores = [np.maximum(0.0, r[:, j]) for j in range(5)]
        q_member = np.array(MODES["per_member"](scores, None, alpha))
        joint_hits += int((test <= q_joint).all(axis=1).sum())
        per_member_hits += int((test <= q_member).all(axis=1).sum())
    total = reps * n_test
    se = np.sqrt(alpha * (1 - alpha) / total)
    assert joint_hits / total >= 1 - alpha - 3 * se
    assert per_member_hits / total < 1 - alpha - 10 * se  # far below: the union of five misses


def test_residuals_come_from_the_ensembles_switching_rollouts():
    env = Highway()
    a, b = ColumnMember(X_L, 0.3, offset=1.0), ColumnMember(X_F, 0.7)
    a.gamma = b.gamma = 0.9
    r = residuals(env, [a, b], 64, initial_generator=stream("test", 2), pick_generator=stream("test-pick", 2),
                  horizon=20)
    assert r.shape == (64, 2) and bool(torch.isfinite(r).all())
    again = residuals(env, [a, b], 64, initial_generator=stream("test", 2), pick_generator=stream("test-pick", 2),
                      horizon=20)
    assert torch.equal(r, again)
