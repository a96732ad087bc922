"""Tables 1 and 2 on the paper's five members: its numbers, transcribed here from paper.tex, sit beside ours.

The smoke run has three members, so these synthetic cells are what checks the five-member rows and the
paper's columns; the smoke tests check the tables' shape on real cells.
"""

import math

import pandas as pd
import pytest

from conftest import outcome_cells
from hjcp.evaluate.names import parse_subset
from hjcp.report.tables import table1, table1_latex, table1_markdown, table2, table2_latex, table2_markdown

# Tables 1 and 2 of paper.tex (tab:member_ensemble_comparison, tab:ensemble_comparison).
PAPER_TABLE1_VIOLATION = [0.08, 0.22, 0.02, 0.04, 0.06, 0.04, 0.06, 0.46]  # members 1-5, multiple, single, pi_nom
PAPER_TABLE1_SUCCESS = [0.92, 0.78, 0.98, 0.96, 0.94, 0.96, 0.94, 0.54]
PAPER_Q_HAT = [1.61, 2.37, 0.87, 1.04, 1.16]
PAPER_TABLE2_VIOLATION = {  # subset: mean, std, best, multiple, single
    "1-2": (0.15, 0.10, 0.08, 0.12, 0.12), "1-3": (0.11, 0.10, 0.02, 0.02, 0.06),
    "1-4": (0.09, 0.09, 0.02, 0.04, 0.08), "1-5": (0.08, 0.08, 0.02, 0.04, 0.06)}
PAPER_TABLE2_SUCCESS = {
    "1-2": (0.85, 0.10, 0.92, 0.88, 0.88), "1-3": (0.89, 0.10, 0.98, 0.98, 0.94),
    "1-4": (0.91, 0.09, 0.98, 0.96, 0.92), "1-5": (0.92, 0.08, 0.98, 0.96, 0.94)}

CONFIGURATIONS = ["multiple", "single", "multiple_joint"]


def _same(values, expected):
    return len(values) == len(expected) and all(
        (math.isnan(v) and e is None) or v == pytest.approx(e) for v, e in zip(values, expected))


def _members_cells(seeds, subsets):
    rates = {f"member{s}": s for s in seeds}  # member s violates s of its 20 trials
    rates.update({f"ensemble{sub}_{c}": i for sub in subsets for i, c in enumerate(CONFIGURATIONS)})
    return outcome_cells({**rates, "nominal": 9})


def test_table1_of_five_members_has_the_papers_numbers_beside_its_own_mode_only():
    seeds = [1, 2, 3, 4, 5]
    t = table1(_members_cells(seeds, ["1-5"]), {s: 0.5 * s for s in seeds}, seeds, 0.06, configurations=CONFIGURATIONS)
    assert t.controller.tolist() == [f"member{s}" for s in seeds] + [
        "ensemble1-5_multiple", "ensemble1-5_single", "ensemble1-5_multiple_joint", "nominal"]
    assert t.violation_rate.tolist() == pytest.approx([s / 20 for s in seeds] + [0, 1 / 20, 2 / 20, 9 / 20])
    paper_violation = PAPER_TABLE1_VIOLATION[:7] + [None] + PAPER_TABLE1_VIOLATION[7:]
    paper_success = PAPER_TABLE1_SUCCESS[:7] + [None] + PAPER_TABLE1_SUCCESS[7:]
    assert _same(t.paper_violation.tolist(), paper_violation)
    assert _same(t.paper_success.tolist(), paper_success)
    assert _same(t.paper_q_hat.tolist(), PAPER_Q_HAT + [None] * 4)
    assert t.q_hat.tolist()[:5] == [0.5 * s for s in seeds]
    md = table1_markdown(t)
    assert "(paper)" in md and "0.22" in md
    assert r"\multicolumn{6}{c}{Ensemble 1-5}" not in table1_latex(t)  # three configurations: three columns
    assert r"\multicolumn{3}{c}{Ensemble 1-5}" in table1_latex(t)


def test_table1_sets_each_members_rows_in_another_mode_after_the_papers_without_its_numbers():
    seeds = [1, 2, 3, 4, 5]
    rates = {f"member{s}_closed_loop_tested": 10 + s for s in seeds}  # member s violates 10 + s of 20 here
    cells = _members_cells(seeds, ["1-5"])
    cells = pd.concat([cells, outcome_cells(rates)], ignore_index=True)
    tested = {s: 2.0 + s for s in seeds}
    t = table1(cells, {s: 0.5 * s for s in seeds}, seeds, 0.06, configurations=CONFIGURATIONS,
               member_modes={"closed_loop_tested": tested})
    assert t.controller.tolist()[5:10] == [f"member{s}_closed_loop_tested" for s in seeds]
    assert t.label.tolist()[5:10] == [f"{s}, closed_loop_tested" for s in seeds]
    rows = t.iloc[5:10]
    assert rows.violation_rate.tolist() == pytest.approx([(10 + s) / 20 for s in seeds])
    assert rows.q_hat.tolist() == [2.0 + s for s in seeds] and rows.paper_violation.isna().all()
    assert rows["mode"].eq("closed_loop_tested").all() and t["mode"].iloc[:5].eq("per_member").all()
    # The paper's own rows keep its numbers; the LaTeX table keeps the paper's shape (its members only)
    assert _same(t.paper_violation.tolist()[:5], PAPER_TABLE1_VIOLATION[:5])
    tex = table1_latex(t)
    assert tex == table1_latex(t.drop(index=range(5, 10)).reset_index(drop=True))
    assert "0.55" in table1_markdown(t) and "closed" not in tex


def test_table1_of_other_members_compares_only_pi_nom_with_the_paper():
    seeds = [1, 2, 3]
    t = table1(_members_cells(seeds, ["1-3"]), {s: 1.0 for s in seeds}, seeds, 0.06, configurations=CONFIGURATIONS)
    assert t.controller.tolist()[-1] == "nominal"
    assert t.paper_violation.iloc[:-1].isna().all() and t.paper_violation.iloc[-1] == 0.46
    assert table1(_members_cells(seeds, ["1-3"]), {s: 1.0 for s in seeds}, seeds, 0.06,
                  configurations=CONFIGURATIONS, paper=False).paper_violation.isna().all()


def test_table2_of_the_papers_subsets_has_its_columns_and_none_for_another_mode():
    seeds, subsets = [1, 2, 3, 4, 5], ["1-2", "1-3", "1-4", "1-5"]
    cells = _members_cells(seeds, subsets)
    t = table2(cells, outcome_cells({f"member{s}": 6 - s for s in seeds}),
               [parse_subset(sub) for sub in subsets], 0.06, configurations=CONFIGURATIONS)
    assert t.subset.tolist() == subsets
    for row in t.itertuples():
        for metric, paper in (("violation", PAPER_TABLE2_VIOLATION), ("success", PAPER_TABLE2_SUCCESS)):
            mean, std, best, multiple, single = paper[row.subset]
            got = [getattr(row, f"paper_{metric}_{k}") for k in ("mean", "std", "best", "multiple", "single")]
            assert got == pytest.approx([mean, std, best, multiple, single])
            assert math.isnan(getattr(row, f"paper_{metric}_multiple_joint"))
        # Chosen on the selection cells, where the highest seed violates least; reported from the evaluation
        # cells, where it violates most.
        last = int(row.subset[-1])
        assert row.best_member == f"member{last}" and row.violation_best == pytest.approx(last / 20)
    assert "0.15" in table2_markdown(t) and "1-5" in table2_latex(t)
