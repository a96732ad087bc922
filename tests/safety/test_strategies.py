"""The strategy registry: a new strategy is one entry, and names, config checks, filters and tables follow."""

import pytest
import torch

from conftest import outcome_cells
from hjcp.systems.highway import Highway
from hjcp.evaluate.names import parse_controller
from hjcp.safety.filters import EnsembleFilter
from hjcp.safety.strategies import STRATEGIES, Strategy, config_problems, ordered
from hjcp.report.tables import table2, table2_latex, table2_markdown


class Constant:
    def __init__(self, value, u):
        self.v, self.u = value, u

    def value(self, x):
        return torch.full(x.shape[:1], self.v)

    def action(self, x):
        return torch.full((x.shape[0], 2), self.u)


@pytest.fixture
def lowest(monkeypatch):
    """A strategy that always hands control to the member with the *smallest* bound."""
    monkeypatch.setitem(STRATEGIES, "lowest", Strategy("lowest", "the most pessimistic member acts",
                                                       lambda bounds, best, active: bounds.argmin(0), False))
    return "lowest"


def test_one_entry_makes_a_usable_strategy(lowest):
    assert parse_controller("ensemble1-3_lowest").strategy == "lowest"
    members = [Constant(-1.0, 0.1), Constant(-3.0, 0.2)]  # both bounds negative: a safe policy must act
    filt = EnsembleFilter(members, [0.0, 0.0], "lowest", env=Highway())
    decision = filt.decide(torch.zeros(4, 10))
    assert decision.source.tolist() == [1] * 4  # the smaller bound, not the argmax
    assert config_problems({"evaluation": {"strategies": ["multiple", "lowest"]},
                            "certify": {"policies": ["ensemble1-2_lowest", "members"]}}) == []


def test_unknown_strategies_are_named():
    problems = config_problems({"evaluation": {"strategies": ["multiple", "majority"]},
                                "certify": {"policies": ["ensemble1-2_majority"]}})
    assert len(problems) == 2 and all("'majority'" in p for p in problems)
    with pytest.raises(ValueError, match="unknown strategy 'majority'"):
        EnsembleFilter([Constant(1.0, 0.0)], [0.0], "majority", env=Highway())
    with pytest.raises(ValueError):
        parse_controller("ensemble1-2_majority")


def test_the_builtin_strategies_by_hand():
    # Member 0's bound is higher at first; at the second step member 1's is.
    class Switching(Constant):
        def __init__(self, values, u):
            self.values, self.u, self.t = values, u, 0

        def value(self, x):
            v = torch.full(x.shape[:1], self.values[min(self.t, len(self.values) - 1)])
            return v

    a, b = Switching([-1.0, -3.0], 0.1), Switching([-2.0, -1.0], 0.2)
    for strategy, expected in (("multiple", [0, 1]), ("single", [0, 0])):
        a.t = b.t = 0
        filt = EnsembleFilter([a, b], [0.0, 0.0], strategy, env=Highway())
        filt.reset(1)
        sources = []
        for step in range(2):
            a.t = b.t = step
            sources.append(int(filt.decide(torch.zeros(1, 10), torch.tensor([0])).source))
        assert sources == expected, strategy


def _cells(controllers, rate):
    return outcome_cells({c: rate[c] for c in controllers})


def test_tables_grow_a_column_per_strategy(lowest):
    strategies = ordered(["single", "lowest", "multiple"])
    assert strategies == ["multiple", "single", "lowest"]  # the registry's order, whatever the config's
    rates = {"member1": 2, "member2": 4, **{f"ensemble1-2_{s}": i for i, s in enumerate(strategies)}}
    t = table2(_cells(rates, rates), _cells(["member1", "member2"], rates), [(1, 2)], 0.06, configurations=strategies)
    assert t.violation_lowest.iloc[0] == pytest.approx(2 / 20)
    assert "ensemble lowest (ours)" in table2_markdown(t)
    tex = table2_latex(t)
    assert r"\texttt{lowest}" in tex and r"\begin{tabular}{c" + "c" * 10 + "}" in tex


def test_table1_gets_a_column_per_mode_with_the_papers_numbers_beside_its_own_mode_only():
    from hjcp.report.tables import table1, table1_latex, table1_markdown

    configurations = ["multiple", "single", "multiple_joint"]
    rates = {"member1": 2, "member2": 4, "nominal": 9,
             **{f"ensemble1-2_{c}": i for i, c in enumerate(configurations, start=1)}}
    cells = _cells(rates, rates)
    t = table1(cells, {1: 1.5, 2: 2.5}, [1, 2], 0.06, configurations=configurations)
    assert t.controller.tolist() == ["member1", "member2", "ensemble1-2_multiple", "ensemble1-2_single",
                                     "ensemble1-2_multiple_joint", "nominal"]
    assert t.strategy.tolist()[2:5] == configurations
    assert t.violation_rate.tolist()[2:5] == pytest.approx([1 / 20, 2 / 20, 3 / 20])
    assert "| ensemble 1-2 multiple, joint |" in table1_markdown(t)
    tex = table1_latex(t)
    assert r"\texttt{multiple, joint}" in tex and r"\multicolumn{3}{c}{Ensemble 1-2}" in tex


def test_only_a_sticky_strategy_can_commit():
    with pytest.raises(ValueError, match="'eager'.*only a sticky strategy"):
        Strategy("eager", "commits without keeping a member", lambda bounds, best, active: best, False, commits=True)
