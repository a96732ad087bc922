"""Every subset against its members: enumeration and the no-worse rule, on hand-made cells."""

import pandas as pd
import pytest

from hjcp.core.conformal import wilson_interval

from hjcp.evaluate.subsets import SUCCESS_SLACK, all_subsets, compare, subset_jobs, subsets_of_job, summary_markdown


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


def _ensemble(subset, violation, success, high):
    return {"subset": subset, "size": 2, "mode": "per_member", "strategy": "multiple", "alpha": 0.06, "trials": 100,
            "violation": violation, "violation_low": 0.0, "violation_high": high, "success": success,
            "success_low": 0.0, "success_high": 1.0}


def test_best_member_is_chosen_on_selection_and_read_from_evaluation():
    # On the selection stream member 2 is best; on the evaluation stream member 1 looks better.
    selection = _cells({"member1": (10, 90), "member2": (2, 98)})
    evaluation = _cells({"member1": (1, 99), "member2": (4, 90)})
    table = compare(pd.DataFrame([_ensemble("1-2", 0.03, 0.89, 0.08)]), evaluation, selection, max_violation=0.05)
    r = table.iloc[0]
    assert r.best_member == "member2" and r.best_violation == pytest.approx(0.04) and r.best_success == 0.90
    assert r.mean_violation == pytest.approx(0.025) and r.mean_success == pytest.approx(0.945)


@pytest.mark.parametrize("above_best_bound, success, no_worse", [
    (0.0, 0.90 - SUCCESS_SLACK, True),         # both conditions hold at their edges
    (0.0, 0.90 - SUCCESS_SLACK - 0.01, False),  # success too low
    (0.01, 0.95, False),                       # violation bound above the best member's
])
def test_no_worse_rule(above_best_bound, success, no_worse):
    selection = _cells({"member1": (10, 90), "member2": (2, 98)})
    evaluation = _cells({"member1": (1, 99), "member2": (4, 90)})
    best_high = wilson_interval(4, 100)[1]  # member2's evaluation violation bound
    ensemble = _ensemble("1-2", 0.04, success, best_high + above_best_bound)
    table = compare(pd.DataFrame([ensemble]), evaluation, selection, max_violation=0.05)
    assert bool(table.no_worse.iloc[0]) is no_worse
    assert ("1 of 1" if no_worse else "0 of 1") in summary_markdown(table)
