"""Draws of members from a pool, and the summary over draws."""

import math

import numpy as np
import pandas as pd
import pytest

from hjcp.evaluate.draws import (across_draws, choose_draws, draw_jobs, draws_markdown, trial_differences,
                                 two_way_bootstrap)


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


def _per_trial(table, trials=1000):
    """Per-trial differences in {-1, 0, 1} whose row means are the table's differences (trials of 1000)."""
    out = {}
    for event in ("violation", "success"):
        rows = []
        for d in table[f"{event}_difference"]:
            k = round(abs(d) * trials)
            rows.append(np.r_[np.full(k, np.sign(d)), np.zeros(trials - k)].astype(np.int8))
        out[event] = np.array(rows)
    return out


def test_summary_over_draws_by_hand():
    margins = {"violation": 0.005, "success": 0.01}
    table = _compared([(0.0, 0.0, 0.01), (0.004, -0.02, 0.3), (0.01, 0.0, 0.5), (-0.002, 0.004, 0.02)])
    per_trial = _per_trial(table)
    r = across_draws(table, per_trial, margins, seed=0).iloc[0]
    assert r.draws == 4 and r.violation_difference == pytest.approx(0.003)
    assert r.success_difference == pytest.approx(-0.004)
    assert r.violation_difference_low <= 0.003 <= r.violation_difference_high
    assert r.violation_difference_worst == 0.01 and r.success_difference_worst == -0.02
    # within margins: draws 1 and 4 (draw 2 loses 0.02 success, draw 3 adds 0.01 violation)
    assert (r.within_margins, r.violation_outside, r.success_outside, r.shown_non_inferior) == (2, 1, 1, 2)
    again = across_draws(table, per_trial, margins, seed=0)
    assert again.equals(across_draws(table, per_trial, margins, seed=0))  # the bootstrap is seeded
    md = draws_markdown(again, table.assign(subset=["1+2", "2+3", "3+4", "1+4"]), margins, [1, 2, 3, 4])
    assert "| joint | multiple |" in md and "2 of 4" in md and "6 possible draws" in md
    assert "two-way bootstrap" in md
    # per-trial differences that do not average to the rows' differences are refused, by name
    wrong = {**per_trial, "violation": np.zeros_like(per_trial["violation"])}
    with pytest.raises(ValueError, match="violation differences do not average"):
        across_draws(table, wrong, margins)


def test_per_trial_differences_pair_each_draw_with_its_best_member():
    cells = pd.DataFrame({"controller": ["member1"] * 4 + ["member2"] * 4, "trial": [3, 2, 1, 0] * 2,
                          "violated": [0, 0, 1, 1, 0, 0, 0, 0], "success": [1, 1, 0, 0, 1, 1, 1, 0]})
    table = pd.DataFrame({"subset": ["1+2", "1+2"], "mode": ["joint", "bonferroni"], "strategy": ["multiple"] * 2,
                          "best_member": ["member1", "member2"]})
    ensembles = table.drop(columns="best_member").assign(violated_trials=["1000", "0101"],
                                                         success_trials=["0111", "1111"])
    d = trial_differences(ensembles, table, cells)
    # member1 by trial 0..3: violated 1,1,0,0, success 0,0,1,1; member2: violated 0,0,0,0, success 0,1,1,1
    assert d["violation"].tolist() == [[0, -1, 0, 0], [0, 1, 0, 1]]
    assert d["success"].tolist() == [[0, 1, 0, 0], [1, 0, 0, 0]]
    with pytest.raises(ValueError, match="not in the order"):
        trial_differences(ensembles.iloc[::-1], table, cells)


def test_two_way_bootstrap_reduces_to_each_one_way_bootstrap():
    """With no variation across trials it is the bootstrap over draws; with none across draws, the bootstrap
    over trials: each compared with scipy's percentile bootstrap of the row or column means."""
    from scipy import stats

    rng = np.random.default_rng(1)
    draws = rng.normal(size=25)
    trials = rng.normal(size=400)
    for means, matrix in ((draws, np.repeat(draws[:, None], 50, axis=1)),
                          (trials, np.repeat(trials[None, :], 10, axis=0))):
        low, high = two_way_bootstrap(matrix, np.random.default_rng(2), resamples=8000)
        ci = stats.bootstrap((means,), np.mean, confidence_level=0.95, n_resamples=8000, method="percentile",
                             random_state=np.random.default_rng(3)).confidence_interval
        width = ci.high - ci.low
        assert low == pytest.approx(ci.low, abs=0.04 * width) and high == pytest.approx(ci.high, abs=0.04 * width)
    assert two_way_bootstrap(np.ones((3, 5)), np.random.default_rng(0)) == (1.0, 1.0)
    with pytest.raises(ValueError, match="draws-by-trials"):
        two_way_bootstrap(np.ones(5), np.random.default_rng(0))


def test_two_way_bootstrap_covers_where_the_bootstrap_over_draws_does_not():
    """A crossed design, difference = mu + a(draw) + b(trial) + noise, in which the trials carry about half the
    variance of the grand mean: the two-way interval covers mu at its level, and is not much wider than the
    exact one; the interval over draws alone (trials held fixed) covers it far less often."""
    rng = np.random.default_rng(7)
    n_draws, n_trials, reps, mu = 20, 200, 300, 0.1
    sd = np.sqrt(1.0 / n_draws + 9.0 / n_trials + 0.25 / (n_draws * n_trials))  # of the grand mean
    covered_two_way = covered_draws = 0
    widths = []
    for _ in range(reps):
        d = (mu + rng.normal(size=(n_draws, 1)) + 3.0 * rng.normal(size=(1, n_trials))
             + 0.5 * rng.normal(size=(n_draws, n_trials)))
        low, high = two_way_bootstrap(d, rng, resamples=1000)
        covered_two_way += low <= mu <= high
        widths.append(high - low)
        row_means = d.mean(axis=1)
        boot = row_means[rng.integers(0, n_draws, size=(1000, n_draws))].mean(axis=1)
        lo, hi = np.quantile(boot, [0.025, 0.975])
        covered_draws += lo <= mu <= hi
    assert covered_two_way / reps >= 0.91  # 95% nominal; percentile intervals over 20 draws run a little short
    assert np.median(widths) <= 1.3 * 2 * 1.96 * sd  # conservative, but not by much
    assert covered_draws / reps <= 0.88  # about 0.84 in theory: it misses the trials' share of the variance
