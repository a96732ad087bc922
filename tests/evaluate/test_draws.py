"""Draws of members from a pool, and the summary over draws."""

import math

import pandas as pd
import pytest

from hjcp.evaluate.draws import across_draws, choose_draws, draw_jobs, draws_markdown


def test_draws_are_distinct_reproducible_subsets_of_the_pool():
    draws = choose_draws(range(1, 11), 5, 30, seed=0)
    assert len(draws) == len(set(draws)) == 30
    assert all(len(d) == 5 and d == tuple(sorted(d)) and set(d) <= set(range(1, 11)) for d in draws)
    assert choose_draws(range(10, 0, -1), 5, 30, seed=0) == draws  # the pool's order does not matter
    assert choose_draws(range(1, 11), 5, 30, seed=1) != draws
    every = choose_draws(range(1, 11), 5, 1000, seed=0)
    assert len(every) == math.comb(10, 5) == 252 and len(set(every)) == 252


@pytest.mark.parametrize("pool, size, count, message", [([1, 1, 2], 2, 1, "repeats"), ([1, 2], 3, 1, "size"),
                                                         ([1, 2, 3], 2, 0, "count")])
def test_bad_draws_are_named(pool, size, count, message):
    with pytest.raises(ValueError, match=message):
        choose_draws(pool, size, count, 0)


def test_draw_jobs_keep_every_draw_once_in_order():
    draws = choose_draws(range(1, 8), 3, 11, seed=2)
    jobs = draw_jobs(draws, 4)
    assert [len(j) for j in jobs] == [4, 4, 3] and [d for j in jobs for d in j] == draws


def _compared(differences):
    rows = []
    for i, (dv, ds, p) in enumerate(differences):
        rows.append({"subset": f"{i}+{i + 1}", "size": 2, "mode": "joint", "strategy": "multiple", "alpha": 0.06,
                     "trials": 1000, "violation_difference": dv, "success_difference": ds, "noninferiority_p": p})
    return pd.DataFrame(rows)


def test_summary_over_draws_by_hand():
    margins = {"violation": 0.005, "success": 0.01}
    table = _compared([(0.0, 0.0, 0.01), (0.004, -0.02, 0.3), (0.01, 0.0, 0.5), (-0.002, 0.004, 0.02)])
    r = across_draws(table, margins, seed=0).iloc[0]
    assert r.draws == 4 and r.violation_difference == pytest.approx(0.003)
    assert r.success_difference == pytest.approx(-0.004)
    assert r.violation_difference_low <= 0.003 <= r.violation_difference_high
    assert r.violation_difference_worst == 0.01 and r.success_difference_worst == -0.02
    # within margins: draws 1 and 4 (draw 2 loses 0.02 success, draw 3 adds 0.01 violation)
    assert (r.within_margins, r.violation_outside, r.success_outside, r.shown_non_inferior) == (2, 1, 1, 2)
    again = across_draws(table, margins, seed=0)
    assert again.equals(across_draws(table, margins, seed=0))  # the bootstrap is seeded
    md = draws_markdown(across_draws(table, margins), table.assign(subset=["1+2", "2+3", "3+4", "1+4"]), margins,
                        [1, 2, 3, 4])
    assert "| joint | multiple |" in md and "2 of 4" in md and "6 possible draws" in md
