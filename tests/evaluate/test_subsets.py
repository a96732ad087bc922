"""Every subset against its members: enumeration and the paired non-inferiority tests, on hand-made cells."""

import numpy as np
import pandas as pd
import pytest

from hjcp.core.inference import agreement_p, benjamini_hochberg, paired_noninferiority
from hjcp.evaluate.subsets import (all_subsets, compare, read_bits, subset_jobs, subsets_of_job, summary_markdown,
                                   trial_bits)


def test_five_seeds_have_26_subsets_of_two_or_more():
    subsets = all_subsets([5, 3, 1, 2, 4])
    assert len(subsets) == 26 == 2**5 - 5 - 1
    assert subsets[0] == (1, 2) and subsets[-1] == (1, 2, 3, 4, 5)
    assert len(set(subsets)) == 26


@pytest.mark.parametrize("seeds", [[5, 3, 1, 2, 4], [2, 9, 4], list(range(1, 11))])
def test_subset_jobs_split_every_subset_exactly_once(seeds):
    jobs = subset_jobs(seeds)
    parts = [subsets_of_job(seeds, size, last) for size, last in jobs]
    flat = [s for part in parts for s in part]
    assert sorted(flat) == sorted(all_subsets(seeds)) and len(flat) == len(set(flat))
    for (size, last), part in zip(jobs, parts):
        assert all(len(s) == size and max(s) == last for s in part)
    # The last job is the full ensemble alone.
    assert jobs[-1] == (len(seeds), max(seeds)) and parts[-1] == [tuple(sorted(seeds))]


def test_a_subset_job_that_holds_nothing_is_refused():
    with pytest.raises(ValueError, match="no subset of 3 members .* ends with seed 2"):
        subsets_of_job([1, 2, 3], 3, 2)


def _cells(counts, trials=100, stream="evaluation"):
    rows = []
    for name, (violations, successes) in counts.items():
        for t in range(trials):
            rows.append({"controller": name, "kind": "member", "members": name[-1], "strategy": None, "alpha": 0.06,
                         "trial": t, "violated": t < violations, "success": violations <= t < violations + successes,
                         "timed_out": t >= violations + successes, "safe_fraction": 0.1})
    return pd.DataFrame(rows)


def _ensemble(subset, violated, succeeded, mode="per_member", strategy="multiple"):
    """An ensemble row with its per-trial outcomes (``violated``, ``succeeded``: booleans per trial)."""
    n = len(violated)
    return {"subset": subset, "size": 2, "mode": mode, "strategy": strategy, "alpha": 0.06, "trials": n,
            "violation": float(np.mean(violated)), "violation_low": 0.0, "violation_high": 1.0,
            "success": float(np.mean(succeeded)), "success_low": 0.0, "success_high": 1.0,
            "violated_trials": trial_bits(violated), "success_trials": trial_bits(succeeded)}


def _outcomes(violations, successes, trials=100):
    t = np.arange(trials)
    return t < violations, (violations <= t) & (t < violations + successes)


def test_trial_bits_round_trip_and_refuse_other_text():
    flags = [True, False, False, True]
    assert trial_bits(flags) == "1001" and read_bits("1001").tolist() == flags
    with pytest.raises(ValueError, match="0s and 1s"):
        read_bits("10x1")


def test_best_member_is_chosen_on_selection_and_read_from_evaluation():
    # On the selection stream member 2 is best; on the evaluation stream member 1 looks better.
    selection = _cells({"member1": (10, 90), "member2": (2, 98)})
    evaluation = _cells({"member1": (1, 99), "member2": (4, 90)})
    table = compare(pd.DataFrame([_ensemble("1-2", *_outcomes(3, 89))]), evaluation, selection, max_violation=0.05)
    r = table.iloc[0]
    assert r.best_member == "member2" and r.best_violation == pytest.approx(0.04) and r.best_success == 0.90
    assert r.mean_violation == pytest.approx(0.025) and r.mean_success == pytest.approx(0.945)
    assert "violated_trials" not in table.columns


def test_paired_tests_use_the_shared_trials_and_benjamini_hochberg_over_the_exploratory_family():
    selection = _cells({"member1": (10, 90), "member2": (2, 98)}, trials=400)
    evaluation = _cells({"member1": (1, 399), "member2": (20, 380)}, trials=400)
    best_violated, best_succeeded = _outcomes(20, 380, 400)
    clear = _outcomes(0, 400, 400)  # never violates, always succeeds: better than member 2 on 20 trials
    same = (best_violated, best_succeeded)
    table = compare(pd.DataFrame([_ensemble("1-2", *clear), _ensemble("1-2", *same, strategy="single")]),
                    evaluation, selection, max_violation=0.05, margins={"violation": 0.01, "success": 0.02})
    first, second = table.iloc[0], table.iloc[1]
    assert first.best_member == "member2" and first.violation_discordant == "0/20"
    expected = paired_noninferiority(clear[0], best_violated, 0.01, confidence=0.9)  # each end a one-sided 95% bound
    assert first.violation_p == expected.p_value and first.violation_difference == pytest.approx(-0.05)
    assert (first.violation_difference_low, first.violation_difference_high) == (expected.low, expected.high)
    # success differences are ensemble minus member: +0.05 here, from the failures' -0.05
    assert first.success_difference == pytest.approx(0.05) and first.success_difference_low > 0
    assert second.violation_discordant == "0/0" and second.violation_difference == 0
    assert table.noninferiority_p.tolist() == [max(first.violation_p, first.success_p),
                                               max(second.violation_p, second.success_p)]
    # an exploratory family: Benjamini-Hochberg over its rows, and each row's agreement p beside it
    assert table.noninferiority_p_bh.tolist() == benjamini_hochberg(table.noninferiority_p.to_numpy()).tolist()
    assert table.non_inferior.tolist() == [True, False]  # equal rates do not show non-inferiority at n = 400
    assert table.agreement_p.tolist() == [max(agreement_p(400, 0.01), agreement_p(400, 0.02))] * 2
    assert second.noninferiority_p == pytest.approx(second.agreement_p)  # it agrees on every trial
    assert first.noninferiority_p < first.agreement_p  # better on 20 trials: below the agreement p
    md = summary_markdown(table)
    assert "| per_member | multiple | 1 of 1 |" in md and "| per_member | single | 0 of 1 |" in md


def test_outcomes_of_other_trials_are_refused():
    selection = _cells({"member1": (10, 90), "member2": (2, 98)})
    evaluation = _cells({"member1": (1, 99), "member2": (4, 90)})
    with pytest.raises(ValueError, match="not the best member's"):
        compare(pd.DataFrame([_ensemble("1-2", *_outcomes(3, 89, trials=50))]), evaluation, selection, 0.05)
