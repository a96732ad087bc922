"""The deployment table: every mode beside the paper's, paired on the shared trials, with its coverage tests."""

import numpy as np
import pandas as pd
import pytest

from hjcp.core.inference import paired_noninferiority
from hjcp.evaluate.coverage import coverage_tests
from hjcp.report.deployment import deployment_markdown, deployment_table


def _cell(controller, violations, successes, trials=200):
    t = np.arange(trials)
    kind = "member" if controller.startswith("member") else "ensemble"
    return pd.DataFrame({"controller": controller, "kind": kind, "members": "1", "strategy": None, "alpha": 0.06,
                         "trial": t, "violated": t < violations, "success": (violations <= t) & (t < violations + successes),
                         "timed_out": t >= violations + successes, "safe_fraction": 0.2})


def _audit(policy, mode, covered, n=500):
    return {"policy": policy, "kind": "member", "mode": mode, "strategy": np.nan, "alpha": 0.06, "target": 0.94,
            "q_hat": 1.0, "n_cal": 2000, "fresh": 0.94, "fresh_low": 0.9, "fresh_high": 0.96, "fresh_n": 100,
            "deployed": covered / n, "deployed_low": 0.0, "deployed_high": 1.0, "deployed_n": n}


def test_each_mode_is_set_beside_the_paper_mode_of_the_same_policy():
    cells = pd.concat([_cell("member1", 6, 190), _cell("member1_closed_loop", 2, 185)], ignore_index=True)
    coverage = coverage_tests(pd.DataFrame([_audit("member1", "per_member", 440),
                                            _audit("member1", "closed_loop", 472)]))
    margins = {"violation": 0.005, "success": 0.01}
    t = deployment_table(cells, coverage, 0.06, margins)
    assert t["mode"].tolist() == ["per_member", "closed_loop"]  # the registry's order
    paper, closed = t.iloc[0], t.iloc[1]
    assert np.isnan(paper.violation_difference)
    assert closed.violation_difference == pytest.approx(-0.02) and closed.success_difference == pytest.approx(-0.025)
    v = paired_noninferiority(_cell("member1_closed_loop", 2, 185).violated.to_numpy(),
                              _cell("member1", 6, 190).violated.to_numpy(), 0.005, confidence=0.9)
    assert (closed.violation_difference_low, closed.violation_difference_high, closed.violation_p) == (
        v.low, v.high, v.p_value)
    assert paper.alphas_rejected == 1 and closed.alphas_rejected == 0 and closed.alphas_tested == 1
    md = deployment_markdown(t, margins)
    assert "| member1 | closed_loop |" in md and "0 of 1" in md and "1 of 1" in md


def test_a_mode_two_audits_cover_takes_the_later_audits_rows_only():
    """closed_loop_tested in `all` at tables.alpha and in the deployment target at every alpha: its tests must
    count each alpha once, from the audit at every alpha, or its Holm family would hold one alpha twice."""
    from hjcp.report.deployment import latest_audits

    def at(policy, mode, alpha, covered):
        return {**_audit(policy, mode, covered), "alpha": alpha}

    of_all = pd.DataFrame([at("member1", "per_member", 0.06, 440), at("member1", "closed_loop_tested", 0.06, 472)])
    of_deployment = pd.DataFrame([at("member1", "closed_loop_tested", a, c) for a, c in ((0.06, 472), (0.2, 400))]
                                 + [at("member1", "closed_loop", 0.06, 470)])
    merged = latest_audits([of_all, of_deployment])
    counted = merged.groupby(["mode", "alpha"]).size().to_dict()
    assert counted == {("per_member", 0.06): 1, ("closed_loop_tested", 0.06): 1, ("closed_loop_tested", 0.2): 1,
                       ("closed_loop", 0.06): 1}
    # the paper's mode, which only `all` audits, keeps its rows; the order is the summaries' order
    assert merged["mode"].tolist() == ["per_member", "closed_loop_tested", "closed_loop_tested", "closed_loop"]
    assert latest_audits([of_all]).equals(of_all)
