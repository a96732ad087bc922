import numpy as np
import pytest
from scipy import stats

from conftest import ColumnMember
from hjcp.systems.highway import X_L, Highway
from hjcp.safety.filters import SwitchingFilter
from hjcp.evaluate.quality import controller_curve
from hjcp.evaluate.risk import binomial_p_value, learn_then_test, risk_controlled, risk_from_curve
from hjcp.core.seeding import stream


def test_p_value_is_the_binomial_lower_tail_by_hand():
    # n = 3, epsilon = 0.5: P(K <= 0) = 1/8, P(K <= 1) = 4/8
    assert binomial_p_value(0, 3, 0.5) == pytest.approx(1 / 8)
    assert binomial_p_value(1, 3, 0.5) == pytest.approx(4 / 8)
    assert binomial_p_value(3, 3, 0.5) == 1.0
    with pytest.raises(ValueError, match="k must be"):
        binomial_p_value(4, 3, 0.5)


def test_fixed_sequence_stops_at_the_first_unrejected_alpha():
    # n = 100, epsilon = 0.1, delta = 0.05: P(Bin(100, 0.1) <= 4) = 0.024 rejects, <= 6 (0.117) does not
    assert binomial_p_value(4, 100, 0.1) < 0.05 < binomial_p_value(6, 100, 0.1)
    r = learn_then_test([0.2, 0.01, 0.05, 0.1], [9, 1, 4, 2], 100, 0.1, 0.05)
    # sorted: 0.01 (k=1), 0.05 (k=4), 0.1 (k=2), 0.2 (k=9); 0.2 is not rejected, so 0.1 is chosen
    assert r.alphas == (0.01, 0.05, 0.1, 0.2) and r.violations == (1, 4, 2, 9)
    assert r.alpha == 0.1
    # a later alpha that would pass again is never reached once one fails
    r = learn_then_test([0.01, 0.05, 0.1], [1, 6, 0], 100, 0.1, 0.05)
    assert r.alpha == 0.01
    assert learn_then_test([0.01], [30], 100, 0.1, 0.05).alpha is None


@pytest.mark.parametrize("risks", [
    (0.01, 0.03, 0.05, 0.08, 0.15),        # crosses epsilon between grid points
    (0.049, 0.051, 0.051, 0.051, 0.2),     # just past epsilon after the first: the hardest case
    (0.06, 0.07, 0.09),                    # no alpha is safe: any choice is an error
])
def test_family_wise_error_is_at_most_delta_by_simulation(risks):
    epsilon, delta, n, reps = 0.05, 0.1, 300, 4000
    rng = np.random.default_rng(42)
    risks = np.asarray(risks)
    alphas = np.linspace(0.01, 0.2, len(risks))
    errors = 0
    for _ in range(reps):
        k = rng.binomial(n, risks)
        chosen = learn_then_test(alphas, k, n, epsilon, delta).alpha
        if chosen is not None and risks[list(alphas).index(chosen)] > epsilon:
            errors += 1
    # the observed error rate must not be significantly above delta (one-sided exact test at 0.001)
    assert stats.binomtest(errors, reps, delta, alternative="greater").pvalue > 0.001, errors / reps


def test_it_has_power_where_risk_is_well_below_epsilon():
    rng = np.random.default_rng(0)
    alphas, risks = [0.01, 0.05, 0.1], np.array([0.01, 0.015, 0.2])
    picks = [learn_then_test(alphas, rng.binomial(1000, risks), 1000, 0.05, 0.05).alpha for _ in range(200)]
    assert picks.count(0.05) > 190


def test_risk_from_a_curve_is_risk_control_on_the_trials_that_gave_the_curve():
    env = Highway()
    member = ColumnMember(X_L, 0.3, offset=1.0)

    def make(alpha):  # a larger alpha, a smaller q: pi_nom acts more often
        q = 1.0 - 4 * alpha
        return SwitchingFilter(member, q, env=env), q

    alphas = [0.02, 0.05, 0.1, 0.2]
    selection = env.sample_initial(300, generator=stream("test-risk-selection", 0))
    fresh = env.sample_initial(200, generator=stream("test-risk-fresh", 0))
    curve = controller_curve(env, make, alphas, selection)
    epsilon = min(float(curve.violation.max()) + 0.05, 0.99)  # an alpha is chosen: the comparison is not vacuous
    row = risk_from_curve(env, make, curve, fresh, epsilon, 0.05)
    assert row == risk_controlled(env, make, alphas, selection, fresh, epsilon, 0.05)
    assert row["alpha"] == learn_then_test(alphas, curve.violations, 300, epsilon, 0.05).alpha is not None
    fresh_curve = controller_curve(env, make, [row["alpha"]], fresh).iloc[0]
    assert (row["fresh_violation"], row["fresh_success"]) == (fresh_curve.violation, fresh_curve.success)
    with pytest.raises(ValueError, match="mixes trial counts"):
        risk_from_curve(env, make, curve.assign(trials=[300, 300, 299, 300]), fresh, epsilon, 0.05)


def test_the_risk_job_finds_each_policys_files_by_their_names_and_refuses_an_undeclared_one(monkeypatch):
    from hjcp.core.layout import Layout
    from hjcp.pipeline import jobs

    L = Layout("r")
    calls = []
    monkeypatch.setattr(jobs, "risk_job", lambda policy, members, quantiles, cells, out, **_: calls.append(
        (policy, members, quantiles, cells, out)))
    members = [L.member(s) for s in (1, 2)]
    quantiles = [L.quantile(s, a) for s in (1, 2) for a in (0.06, 0.2)] + [L.owner_quantile("ensemble1-2_joint", a)
                                                                           for a in (0.06, 0.2)]
    policies = ["member2", "ensemble1-2_single_joint"]
    cells = [L.cell(p, a) for p in policies for a in (0.06, 0.2)]
    jobs.risk_jobs(members, quantiles, cells, [L.risk(p) for p in policies])
    assert calls == [
        ("member2", [L.member(2)], {0.06: [L.quantile(2, 0.06)], 0.2: [L.quantile(2, 0.2)]},
         {0.06: L.cell("member2", 0.06), 0.2: L.cell("member2", 0.2)}, L.risk("member2")),
        ("ensemble1-2_single_joint", members, {a: [L.owner_quantile("ensemble1-2_joint", a)] for a in (0.06, 0.2)},
         {a: L.cell("ensemble1-2_single_joint", a) for a in (0.06, 0.2)}, L.risk("ensemble1-2_single_joint"))]
    with pytest.raises(ValueError, match=r"risk control of member2: no declared file of \(2, 0.2\)"):
        jobs.risk_jobs(members, [q for q in quantiles if q != L.quantile(2, 0.2)], cells, [L.risk("member2")])
    # a policy whose cell at one of the run's alphas is missing is refused, not controlled over fewer alphas
    with pytest.raises(ValueError, match=r"risk control of member2: no declared cell at alphas \[0.2\]"):
        jobs.risk_jobs(members, quantiles, [c for c in cells if c != L.cell("member2", 0.2)], [L.risk("member2")])
    # a mode calibrated by rollouts, which `all` runs at rollout_alphas only, is controlled over those; the
    # paper's mode is still refused fewer alphas
    tested = "member2_closed_loop_tested"
    calls.clear()
    jobs.risk_jobs(members, quantiles + [L.owner_quantile(tested, 0.06)], cells + [L.cell(tested, 0.06)],
                   [L.risk(tested)], rollout_alphas=[0.06])
    assert calls == [(tested, [L.member(2)], {0.06: [L.owner_quantile(tested, 0.06)]}, {0.06: L.cell(tested, 0.06)},
                      L.risk(tested))]
    with pytest.raises(ValueError, match=rf"risk control of {tested}: no declared cell at alphas \[0.1\]"):
        jobs.risk_jobs(members, quantiles, cells + [L.cell(tested, 0.06)], [L.risk(tested)], rollout_alphas=[0.06, 0.1])
    with pytest.raises(ValueError, match=r"risk control of member2: no declared cell at alphas \[0.2\]"):
        jobs.risk_jobs(members, quantiles, [c for c in cells if c != L.cell("member2", 0.2)], [L.risk("member2")],
                       rollout_alphas=[0.06])
