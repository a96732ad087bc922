"""The primary family: its size from an exact power calculation, and verdicts that can come out either way."""

import numpy as np
import pandas as pd
import pytest

from hjcp.core.inference import NUISANCE_GAMMA, agreement_p, holm
from hjcp.evaluate.primary import (exact_power, normal_trials, plan_size, primary_markdown, primary_plan,
                                   primary_table)

MARGINS = {"violation": 0.005, "success": 0.01}


def cell(controller, violated, success=None):
    violated = np.asarray(violated, dtype=bool)
    success = ~violated if success is None else np.asarray(success, dtype=bool)
    return pd.DataFrame({"controller": controller, "kind": "x", "members": "", "strategy": "", "alpha": 0.06,
                         "trial": np.arange(len(violated)), "violated": violated, "success": success,
                         "timed_out": False, "safe_fraction": 0.5})


def flips(n, where):
    out = np.zeros(n, dtype=bool)
    out[list(where)] = True
    return out


def test_the_planned_size_is_the_fewest_multiple_of_the_step_that_reaches_the_power():
    n, achieved = plan_size(0.04, 0.02, 0.05, 0.8, step=100, max_trials=5000)
    assert n % 100 == 0 and achieved == exact_power(n, 0.04, 0.02, 0.05) >= 0.8
    assert exact_power(n - 100, 0.04, 0.02, 0.05) < 0.8  # one step fewer falls short
    # the normal approximation, where the search starts, falls short of the exact test's size: it spends no
    # level on the nuisance and ignores that counts are whole
    assert normal_trials(0.04, 0.02, 0.05, 0.8) < n
    # a cap below the size: the cap, and the power reached there, which falls short
    capped, short = plan_size(0.04, 0.02, 0.05, 0.8, step=100, max_trials=200)
    assert capped == 200 and short == exact_power(200, 0.04, 0.02, 0.05) < 0.8
    # power grows with the trials and falls with the discordance
    assert exact_power(2 * n, 0.04, 0.02, 0.05) > achieved > exact_power(n, 0.08, 0.02, 0.05)


def _family(n_eval=1000):
    members = {f"member{s}": cell(f"member{s}", flips(n_eval, range(10 * s))) for s in (1, 2, 3)}
    selection = {f"member{s}": cell(f"member{s}", flips(200, range(s))) for s in (1, 2, 3)}  # member1 is best
    best = members["member1"].violated.to_numpy()
    ensembles = {  # discordant with member 1 on 20 and on 60 trials of 1,000, in violation
        "multiple": cell("ensemble1-3_multiple", best ^ flips(n_eval, range(500, 520))),
        "single": cell("ensemble1-3_single", best ^ flips(n_eval, range(500, 560))),
    }
    return ensembles, members, selection


def test_the_plan_measures_each_contrasts_discordance_and_sizes_the_stream_for_the_hardest():
    ensembles, members, selection = _family()
    plan = primary_plan(ensembles, members, selection, margins={"violation": 0.02, "success": 0.03}, level=0.05,
                        power=0.8, step=100, max_trials=20000, max_violation=0.05)
    assert plan["best_member"] == "member1" and plan["holm_strictest"] == 0.025
    by = {c["configuration"]: c for c in plan["contrasts"]}
    assert by["multiple"]["violation_discordance"] == 0.02 and by["single"]["violation_discordance"] == 0.06
    n = plan["trials"]
    # sized for the hardest (0.06, violation) at 1 - 0.2 / 2 per event, so that both events reach 0.8 together
    assert n == plan_size(0.06, 0.02, 0.025, 0.9, step=100, max_trials=20000)[0]
    assert by["single"]["violation_power"] >= 0.9 and by["multiple"]["violation_power"] > by["single"]["violation_power"]
    assert all(c["power"] >= 0.8 for c in plan["contrasts"])
    # the agreement p (both the same on every trial) is far below Holm's strictest threshold: a contrast of
    # controllers that behave alike can come out either way
    assert by["single"]["agreement_p"] == max(agreement_p(n, 0.02), agreement_p(n, 0.03)) < 0.025 / 10


def test_the_table_shows_non_inferior_what_is_and_not_what_is_worse_with_holm_over_the_family():
    n = 4000
    best_bad = flips(n, range(0, 400, 10))  # 40 violations of 4,000
    reference = cell("member1", best_bad)
    same = cell("ensemble1-3_multiple", best_bad)  # agrees on every trial: its p is the agreement p
    worse = cell("ensemble1-3_single", best_bad | flips(n, range(1, 4000, 40)))  # 100 more violations: +0.025
    plan = {"best_member": "member1", "trials": n, "level": 0.05, "holm_strictest": 0.025, "power_target": 0.8,
            "margins": MARGINS, "measured_on": "evaluation trials",
            "contrasts": [{"configuration": k, "power": 0.9, "violation_power": 0.95, "success_power": 0.95,
                           "agreement_p": max(agreement_p(n, m) for m in MARGINS.values())}
                          for k in ("multiple", "single")]}
    table = primary_table(plan, {"multiple": same, "single": worse}, reference).set_index("configuration")
    assert table.loc["multiple", "p"] == pytest.approx(table.loc["multiple", "agreement_p"])
    assert table.loc["multiple", "violation_difference"] == 0 and table.loc["single", "violation_difference"] == 0.025
    assert table.loc["single", "violation_bound"] > 0.02 and table.loc["single", "success_bound"] < -0.02
    assert list(table.adjusted_p) == pytest.approx(list(holm(table.p.tolist())))
    assert table.loc["multiple", "verdict"] == "shown non-inferior"
    assert table.loc["single", "verdict"] == "not shown non-inferior"
    text = primary_markdown(table.reset_index(), plan)
    assert "1 of 2 shown non-inferior (Holm, family-wise 0.05)" in text
    # the best member's primary cell must hold the plan's trials
    with pytest.raises(ValueError, match="holds 100 trials, the plan 4000"):
        primary_table(plan, {"multiple": same, "single": worse}, reference.iloc[:100])


def test_a_stream_capped_below_its_size_says_that_its_non_rejections_say_little():
    # At 1,000 trials and margin 0.005 two controllers that agree on every trial get p = 0.0425, above Holm's
    # 0.05 / 8: a family of that size cannot show them non-inferior; at 14,000 it is the test's floor, 0.001
    assert agreement_p(1000, 0.005) > 0.05 / 8 and agreement_p(14000, 0.005) == pytest.approx(NUISANCE_GAMMA)
    ensembles, members, selection = _family()
    capped = primary_plan(ensembles, members, selection, margins={"violation": 0.02, "success": 0.03}, level=0.05,
                          power=0.8, step=100, max_trials=300, max_violation=0.05)
    assert capped["trials"] == 300 and all(c["power"] < 0.8 for c in capped["contrasts"])
    n = capped["trials"]
    same = {k: cell(f"ensemble1-3_{k}", flips(n, range(0, n, 50))) for k in ("multiple", "single")}
    table = primary_table(capped, same, cell("member1", flips(n, range(0, n, 50))))
    text = primary_markdown(table, capped)
    assert "2 of 2 contrasts have power below 0.8 at 300 trials (the stream stopped at primary.max_trials = 300)" in text
    # sized for its power instead, the warning goes, and the same agreement passes with a smaller p
    full = primary_plan(ensembles, members, selection, margins={"violation": 0.02, "success": 0.03}, level=0.05,
                        power=0.8, step=100, max_trials=20000, max_violation=0.05)
    n = full["trials"]
    same = {k: cell(f"ensemble1-3_{k}", flips(n, range(0, n, 50))) for k in ("multiple", "single")}
    sized = primary_table(full, same, cell("member1", flips(n, range(0, n, 50))))
    assert (sized.verdict == "shown non-inferior").all() and "power below" not in primary_markdown(sized, full)
    assert full["trials"] > 300 and (sized.adjusted_p < table.adjusted_p).all()
