import numpy as np
import pandas as pd
import pytest
import torch

from conftest import ColumnMember
from hjcp.safety.calibration import safe_return
from hjcp.core.conformal import conformal_quantile
from hjcp.evaluate.coverage import (audit, audit_policies, deployment_coverage, deployment_from_frame, deployment_states,
                           fresh_coverage, pick_deployment_states)
from hjcp.artifacts import write_csv
from hjcp.systems.highway import X_F, X_L, Highway
from hjcp.safety.filters import EnsembleFilter
from hjcp.systems.highway import nominal_action
from hjcp.core.rollout import simulate
from hjcp.core.seeding import stream


def test_fresh_coverage_by_hand():
    c = fresh_coverage([0.0, 0.5, 1.0, 2.0], 1.0)
    assert (c.covered, c.n, c.rate) == (3, 4, 0.75)
    lo, hi = c.interval
    assert lo < 0.75 < hi


def members():
    # V reads a coordinate that one step leaves unchanged, so the bound's sign is known per trial.
    a, b = ColumnMember(X_L, 0.3, offset=1.0), ColumnMember(X_F, 0.7, offset=-0.2)
    a.gamma = b.gamma = 0.95
    return [a, b]


def test_deployment_states_are_next_states_of_nominal_steps_drawn_uniformly():
    env = Highway()
    # q makes member a's bound x_l - 1.9 (positive on a quarter of the box) and b's x_f - 0.6
    filt = EnsembleFilter(members(), [0.9, 0.8], "multiple", env=env)
    x0 = env.sample_initial(400, generator=stream("test", 5))
    x_next, member, trials, steps = deployment_states(env, filt, x0, stream("test-pick", 5))
    out = simulate(env, filt, x0, record=True)
    assert trials.numel() > 50
    assert torch.equal(x_next, out.states[steps + 1, trials])
    before = out.states[steps, trials]
    assert torch.allclose(x_next, env.step(before, nominal_action(before)))  # pi_nom acted at that step
    assert bool((out.sources[steps, trials] == -1).all())
    bounds = filt.lower_bounds(x_next)
    assert torch.equal(member, bounds.argmax(0)) and bool((bounds.max(0).values > 0).all())
    # uniform over each trial's nominal steps: the picked step's relative rank averages 1/2
    nominal = out.sources[:, trials] == -1
    rank = torch.stack([nominal[: s, i].sum() for i, s in enumerate(steps)]).double()
    rel = (rank + 0.5) / nominal.sum(0).double()
    assert abs(rel.mean().item() - 0.5) < 4 * (1 / 12) ** 0.5 / trials.numel() ** 0.5


def test_deployment_coverage_counts_the_releasing_members_bound():
    env = Highway()
    filt = EnsembleFilter(members(), [0.9, 0.8], "multiple", env=env)
    x0 = env.sample_initial(300, generator=stream("test", 6))
    c = deployment_coverage(env, filt, x0, stream("test-pick", 6), horizon=40)
    x_next, member, _, _ = deployment_states(env, filt, x0, stream("test-pick", 6))
    held = 0
    for i in range(x_next.shape[0]):
        m, q = filt.members[member[i]], filt.quantiles[member[i]]
        v_star = safe_return(env, m, x_next[i : i + 1], m.gamma, 40)
        held += int(m.value(x_next[i : i + 1]).item() - q <= v_star.item())
    assert (c.covered, c.n) == (held, x_next.shape[0])
    # a huge quantile never releases pi_nom: nothing to audit
    silent = EnsembleFilter(members(), [50.0, 50.0], "multiple", env=env)
    assert deployment_coverage(env, silent, x0, stream("test-pick", 6)).n == 0


def test_deployment_states_survive_their_csv_file_exactly(tmp_path):
    env = Highway()
    filt = EnsembleFilter(members(), [0.9, 0.8], "multiple", env=env)
    x0 = env.sample_initial(200, generator=stream("test", 7))
    out = simulate(env, filt, x0, record=True)
    states = pick_deployment_states(filt, out, stream("test-pick", 7))
    write_csv(tmp_path / "states.csv", states.to_frame([4, 9]))
    frame = pd.read_csv(tmp_path / "states.csv")
    x, seeds = deployment_from_frame(frame, env.state_dim)
    assert len(states) > 20 and torch.equal(x, states.x_next)
    assert seeds == [(4, 9)[j] for j in states.member.tolist()]
    assert frame.trial.tolist() == states.trial.tolist() and frame.step.tolist() == states.step.tolist()
    # the rollout must have been recorded
    with pytest.raises(ValueError, match="record=True"):
        pick_deployment_states(filt, simulate(env, filt, x0), stream("test-pick", 7))


def test_audit_reads_each_controllers_states_by_name_and_checks_the_releasing_bound():
    env = Highway()
    seeds = (1, 2)
    ms = dict(zip(seeds, members()))
    scores = {1: np.linspace(0.0, 1.8, 199), 2: np.linspace(0.0, 1.6, 199)}
    alpha = 0.5
    x0 = env.sample_initial(300, generator=stream("test", 8))
    asked, expected = [], {}

    def deployed(name):
        asked.append(name)
        if name.startswith("member"):
            s = int(name[len("member"):])
            filt = EnsembleFilter([ms[s]], [conformal_quantile(scores[s], alpha)], env=env)
        else:  # the paper's per-member quantiles for both modes asked: the check is of the bookkeeping
            filt = EnsembleFilter(list(ms.values()), [conformal_quantile(scores[s], alpha) for s in seeds],
                                  name.split("_")[1], env=env)
        x, member, _, _ = deployment_states(env, filt, x0, stream("test-pick", 8))
        expected[name] = deployment_coverage(env, filt, x0, stream("test-pick", 8))
        return x, [seeds[j] if len(filt.members) > 1 else int(name[len("member"):]) for j in member.tolist()]

    rows = audit(env, ms, scores, {1: scores[1], 2: scores[2]}, alpha, deployed, strategies=("multiple", "single"),
                 modes=["per_member"])
    assert asked == audit_policies(seeds, ("multiple", "single"), ["per_member"]) == [
        "member1", "member2", "ensemble1-2_multiple", "ensemble1-2_single"]
    for row, name in zip(rows, asked):
        c = expected[name]  # the filter deployed from x0 and audited in one go
        assert (row["deployed_n"], round(row["deployed"] * row["deployed_n"])) == (c.n, c.covered) and c.n > 0


def test_safe_returns_computes_each_members_v_star_of_a_state_once():
    from hjcp.evaluate.coverage import SafeReturns

    env = Highway()
    a, b = members()
    x = env.sample_initial(40, generator=stream("test", 9), dtype=torch.float64)
    asked = torch.cat((x[:30], x[10:40], x[:5]))  # 65 rows, 40 distinct states
    v_star = SafeReturns(env, horizon=30)
    got = v_star(a, asked)
    # each row's own rollout, one row at a time (these members' rows do not share a batch's rounding)
    one_by_one = torch.cat([safe_return(env, a, asked[i:i + 1], a.gamma, 30) for i in range(asked.shape[0])])
    assert torch.equal(got, one_by_one) and got.dtype == asked.dtype
    assert (v_star.asked, v_star.computed) == (65, 40)
    calls = a.calls
    assert torch.equal(v_star(a, x[5:25]), one_by_one[5:25])  # remembered: no rollout at all
    assert a.calls == calls and (v_star.asked, v_star.computed) == (85, 40)
    # another member's V* of the same states is its own
    assert torch.equal(v_star(b, x[:3]), safe_return(env, b, x[:3], b.gamma, 30)) and v_star.computed == 43
    # a state that differs in one bit is another state
    nudged = x[:1].clone()
    nudged[0, 4] = torch.nextafter(nudged[0, 4], torch.tensor(100.0, dtype=nudged.dtype))
    v_star(a, nudged)
    assert v_star.computed == 44


def _audit_rows(policy, mode, strategy, covered_by_alpha, n=1000, n_cal=10000):
    rows = []
    for alpha, covered in covered_by_alpha.items():
        rows.append({"policy": policy, "kind": "member" if policy.startswith("member") else "ensemble", "mode": mode,
                     "strategy": strategy, "alpha": alpha, "target": 1 - alpha, "q_hat": 1.0, "n_cal": n_cal,
                     "fresh": 0.95, "fresh_low": 0.9, "fresh_high": 0.97, "fresh_n": 2000,
                     "deployed": covered / n if n else float("nan"), "deployed_low": 0.0, "deployed_high": 1.0,
                     "deployed_n": n})
    return rows


def test_coverage_tests_are_exact_per_row_and_holm_adjusted_per_policy():
    from hjcp.core.conformal import coverage_p_value
    from hjcp.core.inference import detectable_shortfall, holm
    from hjcp.evaluate.coverage import audit_markdown, coverage_tests, holds_everywhere

    rows = (_audit_rows("member1", "per_member", None, {0.06: 880, 0.2: 790})
            + _audit_rows("member1", "closed_loop", None, {0.06: 945, 0.2: 805})
            + _audit_rows("member2", "per_member", None, {0.06: 0, 0.2: 0}, n=0))
    t = coverage_tests(pd.DataFrame(rows))
    first = t[(t.policy == "member1") & (t["mode"] == "per_member")]
    p = [coverage_p_value(880, 1000, 10000, 0.06), coverage_p_value(790, 1000, 10000, 0.2)]
    assert first.deployed_p.tolist() == p
    assert first.deployed_p_holm.tolist() == holm(p).tolist()  # adjusted within the policy, not across policies
    assert first.deployed_rejected.tolist() == [True, False]
    assert first.deployed_detectable.tolist() == [detectable_shortfall(1000, a, 0.05 / 2, 0.8, n_cal=10000)
                                                  for a in (0.06, 0.2)]
    assert not t[t["mode"] == "closed_loop"].deployed_rejected.any()
    silent = t[t.policy == "member2"]
    assert silent.deployed_p.isna().all() and not silent.deployed_rejected.any()
    held = holds_everywhere(t).set_index(["policy", "mode"])
    assert held.loc[("member1", "per_member"), "rejected"] == 1 and held.loc[("member1", "closed_loop"), "rejected"] == 0
    assert ("member2", "per_member") not in held.index  # pi_nom never acted: nothing was tested
    md = audit_markdown(t, 0.06)
    assert "| member1 | per_member |" in md and "| rejected |" in md and "no nominal step" in md


def test_a_quantile_without_states_behind_it_is_tested_as_a_fixed_bound():
    from scipy import stats

    from hjcp.evaluate.coverage import coverage_tests

    t = coverage_tests(pd.DataFrame(_audit_rows("member3", "closed_loop", None, {0.1: 880}, n_cal=0)))
    assert t.deployed_p.iloc[0] == pytest.approx(stats.binom.cdf(880, 1000, 0.9))
