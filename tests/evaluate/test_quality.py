import math

import numpy as np
import pandas as pd

from conftest import ColumnMember
from hjcp.core.conformal import conformal_quantile
from hjcp.systems.highway import X_L, Highway
from hjcp.safety.filters import SwitchingFilter
from hjcp.evaluate.quality import alpha_curve, choose_alpha, judge
from hjcp.core.rollout import simulate
from hjcp.core.seeding import stream


def curve(alphas, violations, successes):
    return pd.DataFrame({"alpha": alphas, "violation": violations, "success": successes})


def test_choose_alpha_takes_the_best_success_among_safe_enough_alphas():
    c = curve([0.01, 0.05, 0.1, 0.2], [0.01, 0.04, 0.05, 0.2], [0.5, 0.9, 0.92, 0.99])
    assert choose_alpha(c) == 0.1  # 0.05 violation is allowed; 0.2 is not
    assert choose_alpha(c, max_violation=0.045) == 0.05
    assert choose_alpha(c, max_violation=0.001) is None
    tie = curve([0.02, 0.01, 0.05], [0.0, 0.0, 0.0], [0.9, 0.9, 0.8])
    assert choose_alpha(tie) == 0.01  # equal success: the more conservative alpha


def test_alpha_curve_and_report_agree_with_direct_rollouts():
    env = Highway()
    # V reads x_l in [1.6, 2.0], so q_hat decides how many trials ever hand over to pi_safe.
    member = ColumnMember(X_L, 0.0, offset=1.0)
    scores = np.random.default_rng(0).uniform(0.0, 1.0, 500)
    x_sel = env.sample_initial(300, generator=stream("test-selection", 0))
    x_rep = env.sample_initial(300, generator=stream("test-report", 0))
    alphas = [0.01, 0.1, 0.5]
    c = alpha_curve(env, member, scores, alphas, x_sel)
    for row in c.itertuples():
        q = conformal_quantile(scores, row.alpha)
        out = simulate(env, SwitchingFilter(member, q, env=env), x_sel)
        assert row.q_hat == q
        assert row.violation == out.violated.double().mean().item()
        assert row.success == out.success.double().mean().item()
        assert math.isclose(row.violation + row.success + row.timeouts, 1.0)
    assert list(c.q_hat) == sorted(c.q_hat, reverse=True)  # smaller alpha, larger q_hat

    verdict = judge(env, member, scores, x_sel, x_rep, alphas, max_violation=1.0)
    assert verdict.alpha == choose_alpha(verdict.selection, 1.0)
    direct = alpha_curve(env, member, scores, [verdict.alpha], x_rep).iloc[0]
    assert verdict.row()["success"] == direct.success and verdict.row()["violation"] == direct.violation
    assert verdict.row()["violation_high"] >= direct.violation


def test_no_eligible_alpha_reports_nan():
    env = Highway()
    member = ColumnMember(X_L, 0.0, offset=1.0)
    x0 = env.sample_initial(50, generator=stream("test-selection", 1))
    verdict = judge(env, member, np.zeros(100), x0, x0, [0.1], max_violation=-1.0)
    assert verdict.alpha is None and math.isnan(verdict.row()["success"])


def summary_rows(rates):
    return pd.DataFrame([{"controller": name, "violation_rate": v, "success_rate": s} for name, v, s in rates])


def test_best_member_rule_by_hand():
    from hjcp.evaluate.quality import best_member

    rows = summary_rows([("member1", 0.06, 0.99), ("member2", 0.02, 0.90), ("member3", 0.05, 0.93)])
    assert best_member(rows) == "member3"  # member1 succeeds more but violates past 0.05
    assert best_member(rows, max_violation=0.03) == "member2"
    assert best_member(rows, max_violation=0.01) == "member2"  # none within: the lowest violation
    tie = summary_rows([("member4", 0.03, 0.9), ("member5", 0.01, 0.9), ("member6", 0.01, 0.9)])
    assert best_member(tie) == "member5"  # equal success: lower violation, then the first listed


def test_actor_gap_against_a_critic_with_a_known_maximiser():
    import torch

    from hjcp.evaluate.quality import actor_gap
    from hjcp.core.seeding import stream

    centre = torch.tensor([0.3, -0.2])

    class Quadratic:  # Q(x, u) = -|u - centre|^2, maximised at u = centre whatever x
        def __init__(self, offset):
            self.offset = offset

        def actor(self, x):
            return (centre + self.offset).expand(x.shape[0], 2)

        def critic(self, x, u):
            return -((u - centre) ** 2).sum(-1)

    x = torch.zeros(50, 10)
    exact, _ = actor_gap(Quadratic(torch.zeros(2)), x, generator=stream("t", 0))
    assert torch.equal(exact, torch.zeros(50))  # no control beats the maximiser
    off, q_pi = actor_gap(Quadratic(torch.tensor([0.5, 0.0])), x, controls=4096, generator=stream("t", 1))
    assert torch.allclose(q_pi, torch.full((50,), -0.25))
    assert bool((off <= 0.25).all()) and bool((off > 0.24).all())  # the best random control comes close to 0


def test_curve_validation_judges_on_the_held_out_validation_streams():
    from hjcp.safety.calibration import calibrate
    from hjcp.evaluate.quality import CurveValidation

    env = Highway()
    member = ColumnMember(X_L, 0.0, offset=1.0)
    member.gamma = 0.99
    alphas = [0.05, 0.2, 0.5]
    validate = CurveValidation(env, 3, n_cal=60, trials=80, alphas=alphas, max_violation=1.0)
    got = validate(member)
    # Recomputed from the named streams by hand: calibration, then the curve on the validation trials.
    scores = calibrate(env, member, 60, initial_generator=stream("validation-calibration", 3),
                       pick_generator=stream("validation-pick", 3)).score.to_numpy()
    c = alpha_curve(env, member, scores, alphas, env.sample_initial(80, generator=stream("validation", 3)))
    chosen = c[c.alpha == choose_alpha(c, 1.0)].iloc[0]
    assert got == {"val_quality": chosen.success, "val_alpha": chosen.alpha, "val_violation": chosen.violation}

    strict = CurveValidation(env, 3, n_cal=60, trials=80, alphas=alphas, max_violation=-1.0)(member)
    assert strict["val_quality"] == 0.0 and math.isnan(strict["val_alpha"])
    assert strict["val_violation"] == c.violation.min()
