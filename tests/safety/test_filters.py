import math

import pytest
import torch

from conftest import FIXED, ColumnMember, state_with
from hjcp.systems.highway import Highway
from hjcp.safety.filters import EnsembleFilter, SwitchingFilter
from hjcp.systems.highway import nominal_action


def members(n):
    return [ColumnMember(FIXED[j], label=0.1 * (j + 1)) for j in range(n)]


def test_algorithm1_switches_on_the_calibrated_bound():
    (m,) = members(1)
    f = SwitchingFilter(m, q=0.5, env=Highway())
    # V(x_next) = x_f: 0.9 - 0.5 > 0 -> nominal; 0.5 - 0.5 = 0 -> safe (strict >); 0.2 -> safe
    x = state_with([(0.9,), (0.5,), (0.2,)])
    f.reset(3)
    d = f.decide(x)
    assert d.source.tolist() == [-1, 0, 0]
    assert torch.equal(d.action[0], nominal_action(x[:1])[0])
    assert d.action[1].tolist() == pytest.approx([-0.9, 0.1])
    # only the rows that needed it ran pi_safe
    assert m.calls == 2


def test_algorithm1_uses_value_at_the_predicted_nominal_state():
    class YMember(ColumnMember):
        def value(self, x):  # V = y_e, which the step moves
            return x[:, 4]

    m = YMember(0, 0.3)
    x = state_with([(0.5,)])
    x_next = Highway().step(x, nominal_action(x))
    q_between = (x[0, 4] + x_next[0, 4]).item() / 2  # y_e grows: V(x) < q < V(x_next)
    f = SwitchingFilter(m, q=q_between, env=Highway())
    f.reset(1)
    assert f.decide(x).source.tolist() == [-1]


def test_infinite_quantile_always_uses_the_safe_policy():
    f = SwitchingFilter(members(1)[0], q=math.inf, env=Highway())
    f.reset(2)
    assert f.decide(state_with([(100.0,), (-1.0,)])).source.tolist() == [0, 0]


def test_multiple_takes_the_argmax_every_step_and_nominal_releases():
    f = EnsembleFilter(members(3), [0.0, 0.0, 0.0], "multiple", env=Highway())
    f.reset(1)
    # step 1: all bounds <= 0, member 1 the largest
    assert f.decide(state_with([(-3.0, -1.0, -2.0)])).source.tolist() == [1]
    # step 2: still unsafe, now member 2 is the largest: multiple re-chooses
    assert f.decide(state_with([(-3.0, -2.0, -0.5)])).source.tolist() == [2]
    # step 3: one member vouches for nominal
    assert f.decide(state_with([(-3.0, 0.1, -0.5)])).source.tolist() == [-1]


def test_single_keeps_its_member_until_release():
    f = EnsembleFilter(members(3), [0.0, 0.0, 0.0], "single", env=Highway())
    f.reset(1)
    assert f.decide(state_with([(-3.0, -1.0, -2.0)])).source.tolist() == [1]
    # member 2 is now the safest, but single stays with member 1
    d = f.decide(state_with([(-3.0, -2.0, -0.5)]))
    assert d.source.tolist() == [1]
    assert d.action[0].tolist() == pytest.approx([-0.9, 0.2])
    # release: some max bound > 0 -> nominal, active cleared
    assert f.decide(state_with([(0.2, -2.0, -0.5)])).source.tolist() == [-1]
    # the next unsafe step chooses afresh by argmax
    assert f.decide(state_with([(-3.0, -2.0, -0.5)])).source.tolist() == [2]


def test_single_follows_the_box_not_the_prose_on_release():
    # active member 0's own bound stays <= 0 while member 1 vouches for nominal:
    # the box releases (nominal acts), the prose would keep member 0.
    f = EnsembleFilter(members(2), [0.0, 0.0], "single", env=Highway())
    f.reset(1)
    assert f.decide(state_with([(-0.1, -0.5)])).source.tolist() == [0]
    assert f.decide(state_with([(-0.2, 0.3)])).source.tolist() == [-1]


def test_committed_falls_back_on_the_member_that_released_nominal():
    f = EnsembleFilter(members(3), [0.0, 0.0, 0.0], "committed", env=Highway())
    f.reset(2)
    # trial 0: member 1 vouches for nominal (the largest positive bound); trial 1: nobody does, member 2 acts
    assert f.decide(state_with([(-3.0, 0.4, 0.1), (-3.0, -2.0, -0.5)])).source.tolist() == [-1, 2]
    # now member 0's bound is the largest: trial 0 falls back on member 1, which released it; trial 1 keeps 2
    d = f.decide(state_with([(-0.1, -2.0, -0.5), (-0.1, -2.0, -1.0)]))
    assert d.source.tolist() == [1, 2]
    assert d.action[0].tolist() == pytest.approx([-0.9, 0.2])
    # a release by member 0 moves trial 0's commitment to it; single would have chosen member 2 afresh
    assert f.decide(state_with([(0.3, -2.0, 0.2), (0.3, -2.0, 0.2)])).source.tolist() == [-1, -1]
    assert f.decide(state_with([(-1.0, -2.0, -0.5), (-1.0, -2.0, -0.5)])).source.tolist() == [0, 0]
    single = EnsembleFilter(members(3), [0.0, 0.0, 0.0], "single", env=Highway())
    single.reset(1)
    single.decide(state_with([(0.3, -2.0, 0.2)]))
    assert single.decide(state_with([(-1.0, -2.0, -0.5)])).source.tolist() == [2]


def test_committed_is_algorithm1_with_one_member():
    x = state_with([(-1.0,), (0.4,), (-0.2,)])
    f = EnsembleFilter(members(1), [0.0], "committed", env=Highway())
    f.reset(3)
    assert f.decide(x).source.tolist() == [0, -1, 0]
    assert f.decide(x[[1, 0, 2]]).source.tolist() == [-1, 0, 0]


def test_unanimous_releases_only_when_every_member_vouches():
    x = state_with([(0.2, -0.1, 0.3), (0.2, 0.1, 0.3), (-0.5, -0.2, -0.4)])
    paper, unanimous = (EnsembleFilter(members(3), [0.0, 0.0, 0.0], s, env=Highway()) for s in ("multiple", "unanimous"))
    assert paper.decide(x).source.tolist() == [-1, -1, 1]
    assert unanimous.decide(x).source.tolist() == [2, -1, 1]  # one doubting member: the argmax's pi_safe acts


def test_confident_chooses_by_each_members_bound_at_the_current_state():
    from hjcp.systems.highway import V_F, Y_E

    x = state_with([(0.0,)])
    dy = (Highway().step(x, nominal_action(x))[0, Y_E] - x[0, Y_E]).item()  # y_e moves forward under pi_nom
    assert dy > 0.01
    moving = ColumnMember(Y_E, 0.1, offset=x[0, Y_E].item() + dy + 0.5)  # -0.5 at x_next, -0.5 - dy at x
    steady = ColumnMember(V_F, 0.2)  # the same value at x and x_next, set between the two
    x[0, V_F] = -0.5 - dy / 2
    paper, confident = (EnsembleFilter([moving, steady], [0.0, 0.0], s, env=Highway()) for s in ("multiple", "confident"))
    assert paper.decide(x).source.tolist() == [0]
    assert confident.decide(x).source.tolist() == [1]
    x[0, V_F] = 0.1  # a vouching member releases pi_nom under either strategy
    assert confident.decide(x).source.tolist() == [-1] == paper.decide(x).source.tolist()


def test_quantiles_shift_each_member_bound():
    # raw values 1.0 and 0.8, quantiles 1.5 and 0.2 -> bounds -0.5 and 0.6: nominal
    f = EnsembleFilter(members(2), [1.5, 0.2], "multiple", env=Highway())
    f.reset(1)
    assert f.decide(state_with([(1.0, 0.8)])).source.tolist() == [-1]
    # quantiles 1.5 and 1.0 -> bounds -0.5 and -0.2: member 1
    f = EnsembleFilter(members(2), [1.5, 1.0], "multiple", env=Highway())
    f.reset(1)
    assert f.decide(state_with([(1.0, 0.8)])).source.tolist() == [1]


def test_single_state_is_per_trial_and_follows_rows():
    f = EnsembleFilter(members(2), [0.0, 0.0], "single", env=Highway())
    f.reset(3)
    # trial 0 activates member 0, trial 1 member 1, trial 2 stays nominal
    d = f.decide(state_with([(-1.0, -2.0), (-2.0, -1.0), (1.0, 1.0)]))
    assert d.source.tolist() == [0, 1, -1]
    # only trials 2 and 1 are still running (in that order); bounds now favour the other member
    d = f.decide(state_with([(-2.0, -1.0), (-1.0, -2.0)]), rows=torch.tensor([2, 1]))
    assert d.source.tolist() == [1, 1]  # trial 2 chooses afresh, trial 1 keeps member 1
    d = f.decide(state_with([(-1.0, -2.0)]), rows=torch.tensor([0]))
    assert d.source.tolist() == [0]  # trial 0 kept member 0 through the step it skipped


def test_single_and_multiple_agree_with_one_member():
    x = state_with([(-1.0,), (0.4,), (-0.2,)])
    for strategy in ("single", "multiple"):
        f = EnsembleFilter(members(1), [0.0], strategy, env=Highway())
        f.reset(3)
        assert f.decide(x).source.tolist() == [0, -1, 0]


def test_bad_filter_arguments():
    with pytest.raises(ValueError, match="strategy"):
        EnsembleFilter(members(1), [0.0], "majority", env=Highway())
    with pytest.raises(ValueError, match="2 members but 1 quantiles"):
        EnsembleFilter(members(2), [0.0], env=Highway())
    with pytest.raises(TypeError, match="value"):
        EnsembleFilter([object()], [0.0], env=Highway())
    f = EnsembleFilter(members(1), [0.0], "single", env=Highway())
    with pytest.raises(RuntimeError, match="reset"):
        f.decide(state_with([(-1.0,)]))


class Linear:
    """V(x) = w . x + b, batch for batch the same numbers; pi_safe a constant control; counts its rows."""

    def __init__(self, w, b, u):
        self.w, self.b, self.u = w, b, u
        self.rows = 0

    def value(self, x):
        self.rows += x.shape[0]
        return (x * self.w).sum(-1) + self.b

    def action(self, x):
        return torch.tensor([-0.5, self.u], dtype=x.dtype).expand(x.shape[0], 2).clone()


def _linear_members(generator):
    return [Linear(0.3 * torch.randn(10, generator=generator, dtype=torch.float64),
                   float(torch.randn((), generator=generator, dtype=torch.float64)), 0.3 * (j - 1))
            for j in range(3)]


@pytest.mark.parametrize("strategy", ["multiple", "single", "confident"])
def test_asking_members_until_one_vouches_changes_no_rollout(strategy, monkeypatch):
    """The filter stops evaluating a row's members at its first voucher; the rollout is the one of evaluating
    every bound at every step, as the algorithm box does (the reference here)."""
    from hjcp.core.rollout import simulate
    from hjcp.core.seeding import stream
    from hjcp.safety.strategies import Strategy

    env = Highway()
    x0 = env.sample_initial(300, generator=stream("test", 3), dtype=torch.float64)
    lazy_members, full_members = (_linear_members(stream("test", 4)) for _ in range(2))
    quantiles = [0.1, 0.2, 0.0]
    lazy = simulate(env, EnsembleFilter(lazy_members, quantiles, strategy, env=env), x0, 60, record=True)
    with monkeypatch.context() as patch:
        patch.setattr(Strategy, "reads_first_voucher_only", property(lambda self: False))
        full = simulate(env, EnsembleFilter(full_members, quantiles, strategy, env=env), x0, 60, record=True)
    assert (full.sources == -1).any() and (full.sources >= 0).any()  # pi_nom and some pi_safe both act
    for field in ("violated", "success", "steps", "safe_steps", "switches", "states", "sources"):
        assert torch.equal(getattr(lazy, field), getattr(full, field)), field
    assert sum(m.rows for m in lazy_members) < sum(m.rows for m in full_members)


def test_members_are_asked_in_the_order_of_the_first_steps_vouches():
    from hjcp.systems.highway import X_F

    on_x_f = torch.zeros(10, dtype=torch.float64)
    on_x_f[X_F] = 1.0
    # First step, every bound: member 0 (V = x_f) vouches for one row, member 1 for none, member 2 for both.
    a, b, c = Linear(on_x_f, 0.0, 0.0), Linear(0 * on_x_f, -1.0, 0.0), Linear(0 * on_x_f, 1.0, 0.0)
    f = EnsembleFilter([a, b, c], [0.0, 0.0, 0.0], "multiple", env=Highway())
    f.reset(2)
    x = state_with([(0.5,), (-0.5,)])
    assert f.decide(x).source.tolist() == [-1, -1] and [m.rows for m in (a, b, c)] == [2, 2, 2]
    # The order is now c, a, b: c vouches for every row, so neither a nor b is evaluated.
    assert f.decide(x).source.tolist() == [-1, -1] and [m.rows for m in (a, b, c)] == [2, 2, 4]
    c.b = -0.7  # c vouches for no row: a is asked next on both and vouches for the first; b sees the second,
    # where no member vouches, and the argmax (a, at -0.5) acts
    assert f.decide(x).source.tolist() == [-1, 0] and [m.rows for m in (a, b, c)] == [4, 3, 6]
    f.reset(2)  # a new batch asks everyone again
    f.decide(x)
    assert [m.rows for m in (a, b, c)] == [6, 5, 8]


def test_a_nan_bound_is_unsafe_where_it_is_evaluated():
    zero = torch.zeros(10, dtype=torch.float64)
    x = state_with([(0.0,)])
    for strategy, after_nan in (("multiple", -1), ("committed", 0)):
        a, c = Linear(zero, 1.0, 0.0), Linear(zero, 0.5, 0.0)
        f = EnsembleFilter([a, c], [0.0, 0.0], strategy, env=Highway())
        f.reset(1)
        assert f.decide(x, torch.tensor([0])).source.tolist() == [-1]  # both vouch; a is asked first from now on
        c.b = float("nan")
        # multiple: a vouches, so c's bound is never computed and pi_nom acts; committed evaluates both bounds,
        # and the NaN makes the step unsafe: a, which vouched for the first step, is committed to and acts
        assert f.decide(x, torch.tensor([0])).source.tolist() == [after_nan], strategy
        assert c.rows == (1 if strategy == "multiple" else 2)
