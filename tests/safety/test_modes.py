import numpy as np
import pytest
import torch

from conftest import ColumnMember
from hjcp.core.conformal import conformal_quantile
from hjcp.safety.modes import MODES, joint_calibration, residuals
from hjcp.systems.highway import X_F, X_L, Highway
from hjcp.core.seeding import stream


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
    with pytest.raises(ValueError, match="joint mode needs"):
        MODES["joint"](scores, None, 0.1)
    with pytest.raises(ValueError, match="bonferroni mode needs"):
        MODES["bonferroni"](scores, None, 0.1)
    with pytest.raises(ValueError, match="come from rollouts"):
        MODES["closed_loop"](scores, None, 0.1)


def test_bonferroni_is_each_member_at_alpha_over_m_on_the_ensembles_own_states():
    # Residuals of two members at the same 100 states: member j's quantile is its own column's at alpha / 2,
    # rank ceil(101 * 0.95) = 96 of max(0, r_j), by hand.
    r = np.stack([np.arange(1.0, 101.0), -np.arange(1.0, 101.0) + 50], axis=1)
    joint = joint_calibration(r)
    scores = [np.zeros(3), np.zeros(3)]  # the members' own sets play no part
    # column 2 runs 49 down to -50: max(0, .) sorted is 51 zeros, then 1 to 49, so rank 96 is 45
    assert MODES["bonferroni"](scores, joint, 0.1) == [96.0, 45.0]
    assert MODES["bonferroni"].calibration_size(scores, joint) == 100
    assert MODES["joint"].calibration_size(scores, joint) == 50 == len(joint.scores)
    with pytest.raises(ValueError, match="holds 2 members, not 3"):
        MODES["bonferroni"]([np.zeros(3)] * 3, joint, 0.1)


def test_bonferroni_on_shared_states_holds_jointly_where_separate_sets_need_not():
    """The union bound needs one distribution. Five members calibrated at alpha / 5 on the ensemble's own
    states cover all five bounds at once with probability >= 1 - alpha there (by simulation); calibrated on
    sets of their own, drawn where one member's residuals are smaller, they fall short."""
    rng = np.random.default_rng(3)
    alpha, n_cal, n_test, reps = 0.1, 500, 200, 200
    shared_hits = separate_hits = 0
    for _ in range(reps):
        r = rng.normal(size=(n_cal, 5))
        test = rng.normal(size=(n_test, 5))
        shared = np.array(MODES["bonferroni"]([np.zeros(1)] * 5, joint_calibration(r), alpha))
        own = [np.maximum(0.0, rng.normal(size=n_cal) * (0.6 if j == 0 else 1.0)) for j in range(5)]
        separate = np.array([conformal_quantile(s, alpha / 5) for s in own])
        shared_hits += int((test <= shared).all(axis=1).sum())
        separate_hits += int((test <= separate).all(axis=1).sum())
    total = reps * n_test
    se = np.sqrt(alpha * (1 - alpha) / total)
    assert shared_hits / total >= 1 - alpha - 3 * se
    assert separate_hits / total < 1 - alpha - 5 * se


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


def test_controller_names_carry_the_mode_and_round_trip():
    from hjcp.evaluate.names import configuration, parse_controller

    spec = parse_controller("ensemble1-5_single_joint")
    assert (spec.members, spec.strategy, spec.mode) == ((1, 2, 3, 4, 5), "single", "joint")
    assert spec.name == "ensemble1-5_single_joint" and spec.configuration == "single_joint"
    assert parse_controller("ensemble1+3_multiple").mode == "per_member"  # the paper's mode has no suffix
    assert parse_controller("ensemble1+3_multiple").name == "ensemble1+3_multiple"
    # The paper's mode reads a quantile file per member; every other mode one file for the ensemble.
    assert parse_controller("ensemble1+3_multiple").quantiles_per_member and parse_controller("member2").quantiles_per_member
    assert not spec.quantiles_per_member
    assert configuration("multiple", "bonferroni") == "multiple_bonferroni"
    for bad in ("ensemble1-5_multiple_per_member", "ensemble1-5_multiple_median", "ensemble1-5_joint",
                "member3_joint", "member3_per_member"):
        with pytest.raises(ValueError, match="ensemble<subset>_<strategy>_<mode>"):
            parse_controller(bad)
    # A mode that calibrates one member names it too, and keeps its quantiles under its own name.
    member = parse_controller("member3_closed_loop")
    assert (member.kind, member.members, member.mode) == ("member", (3,), "closed_loop")
    assert member.name == "member3_closed_loop" and member.quantile_owner == "member3_closed_loop"
    assert not member.quantiles_per_member
    assert parse_controller("ensemble1-5_single_closed_loop").quantile_owner == "ensemble1-5_closed_loop"
    with pytest.raises(ValueError, match="one quantile file per member"):
        parse_controller("member3").quantile_owner


def test_one_registry_entry_makes_a_usable_mode(monkeypatch):
    """A mode is one entry: it is then a controller name, passes the config check and writes quantile files."""
    from hjcp.safety.modes import Mode, config_problems, quantile_record
    from hjcp.evaluate.names import parse_controller

    monkeypatch.setitem(MODES, "doubled", Mode("doubled", "twice the paper's quantile",
                                               lambda scores, joint, alpha: [2 * conformal_quantile(s, alpha)
                                                                             for s in scores], False))
    assert parse_controller("ensemble1-2_multiple_doubled").mode == "doubled"
    config = {"evaluation": {"modes": ["per_member", "doubled"]}}
    assert config_problems(config) == []
    scores = [np.arange(1.0, 101.0), np.arange(1.0, 101.0) * 3]
    record = quantile_record("doubled", [1, 2], scores, None, 0.1)
    assert record["q_hat"] == {"1": 2 * 91.0, "2": 6 * 91.0}  # rank ceil(101 * 0.9) = 91 of 1..100


def test_unknown_or_missing_modes_are_named():
    from hjcp.safety.modes import config_problems

    problems = config_problems({"evaluation": {"modes": ["joint", "median"]}})
    assert any("'median'" in p for p in problems) and any("'per_member'" in p for p in problems)


def test_ensemble_quantile_files_round_trip_and_refuse_what_does_not_match(tmp_path):
    import json

    from hjcp.safety.modes import quantile_record
    from hjcp.artifacts import ArtifactError, read_ensemble_quantiles

    # 100 shared states; the second member's residuals are all above 1, its rank 96 of 100 is 2.0 + 95
    r = np.stack([np.arange(1.0, 101.0), np.arange(1.0, 101.0) + 1.0], axis=1)
    record = quantile_record("bonferroni", [3, 5], [np.zeros(2)] * 2, joint_calibration(r), 0.1)
    path = tmp_path / "alpha0.1.json"
    path.write_text(json.dumps(record))
    q = read_ensemble_quantiles(path, 0.1, [5, 3], "bonferroni")
    assert q == {3: 96.0, 5: 97.0}  # rank ceil(101 * 0.95) = 96 of 1..100 and of 2..101, by hand
    tiny = joint_calibration(np.ones((10, 2)))
    assert quantile_record("bonferroni", [3, 5], [np.zeros(2)] * 2, tiny, 0.1)["q_hat"] == {"3": "inf", "5": "inf"}
    scores = [np.arange(1.0, 101.0), np.full(5, 2.0)]
    for args, message in (((0.2, [3, 5], "bonferroni"), "alpha = 0.1"), ((0.1, [3], "bonferroni"), "seeds"),
                          ((0.1, [3, 5], "joint"), "mode 'bonferroni'")):
        with pytest.raises(ArtifactError, match=message):
            read_ensemble_quantiles(path, *args)
    with pytest.raises(ValueError, match="needs a JointCalibration"):
        quantile_record("joint", [3, 5], scores, None, 0.1)


def test_configuration_labels_split_at_the_modes_suffix_only():
    from hjcp.evaluate.names import configuration, configuration_label

    assert configuration_label(configuration("multiple", "joint")) == "multiple, joint"
    assert configuration_label(configuration("single")) == "single"
    assert configuration_label("two_step") == "two_step"  # an underscore that is no mode's suffix stays
