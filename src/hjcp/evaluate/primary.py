"""The primary comparison: the full ensemble in each calibration mode and strategy against its best member, a
family fixed in the config before any data, on a fresh paired stream whose size a power calculation sets.

**The family.** Each contrast is one configuration of the full ensemble (``primary.configurations``, at most
8: a strategy in a calibration mode, as Table 1 keys them) at ``tables.alpha`` against the best member, chosen
by Table 2's rule on the selection stream. Its null hypothesis is "the ensemble is worse than its best member
by a margin or more, in violation or in success"; it is rejected, the ensemble *shown non-inferior*, when both
exact paired tests of ``hjcp.core.inference.paired_noninferiority`` reject (the intersection-union p: the
larger of the two), after Holm's adjustment over the family at family-wise ``primary.level``.

**The size.** Per contrast and event, the discordance (the share of trials on which the ensemble and its best
member differ) is measured on the evaluation trials, which the primary stream does not reuse. At the largest
discordance of each event, the fewest trials (a multiple of ``primary.step``) at which the exact test at
``level / m`` (Holm's strictest step, for ``m`` contrasts) rejects with probability at least
``1 - (1 - primary.power) / 2`` when the ensemble is exactly as good as its best member, so that both events'
tests reject with probability at least ``primary.power`` (``paired_rejection``, exact); the larger of the two
events, at most ``primary.max_trials``. (The search assumes that power rises with the size; an exact test's
power zigzags a little, so the size is the fewest on the path searched, and its power is exact.) At that
size each event's power is recomputed exactly for the contrast's own discordances; the contrast's is at
least one less both misses. Its agreement p, the p if ensemble and member agreed on every trial (an
ensemble better on some trials gets lower, down to the test's floor ``NUISANCE_GAMMA``), is stated beside its
verdict, so that a reader sees that a verdict could have come out either way.

The exploratory family (every subset, ``hjcp.evaluate.subsets``) reuses the evaluation trials and makes no
such promise.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np

# pandas only where a function needs it: the plan (and so every job's Snakefile) reads MAX_CONTRASTS
if TYPE_CHECKING:
    import pandas as pd

EVENTS = ("violation", "success")
MAX_CONTRASTS = 8


def bad(frame, event: str) -> np.ndarray:
    """Per trial, whether the event's bad outcome happened: a violation, or a failure to succeed."""
    if event == "violation":
        return np.asarray(frame["violated"], dtype=bool)
    return ~np.asarray(frame["success"], dtype=bool)


def discordance(candidate, reference, event: str) -> float:
    """The share of shared trials on which the two differ in ``event`` (candidate and reference are frames of
    per-trial outcomes, trial by trial the same initial state)."""
    a, b = bad(candidate, event), bad(reference, event)
    if a.shape != b.shape or a.size == 0:
        raise ValueError(f"need two equal, non-empty per-trial vectors, got {a.shape} and {b.shape}")
    return float((a != b).mean())


def normal_trials(p_discordant: float, margin: float, level: float, power: float) -> int:
    """The normal approximation of the paired test's size at equal rates: ``p_d (z_level + z_power)^2 /
    margin^2``, where to start the exact search."""
    from scipy import stats

    z = stats.norm.isf(level) + stats.norm.isf(1 - power)
    return max(1, int(math.ceil(p_discordant * z * z / (margin * margin))))


def exact_power(n: int, p_discordant: float, margin: float, level: float) -> float:
    """The exact probability that the paired test of "worse by ``margin``" rejects at ``level`` on ``n``
    trials when the two controllers are equally good and differ on a share ``p_discordant`` of trials."""
    from hjcp.core.inference import paired_rejection

    return paired_rejection(int(n), p_discordant / 2, p_discordant / 2, margin, level)


def plan_size(p_discordant: float, margin: float, level: float, power: float, *, step: int,
              max_trials: int) -> tuple[int, float]:
    """The fewest trials, a multiple of ``step`` and at most ``max_trials``, at which ``exact_power`` reaches
    ``power``: ``(n, its power)``; ``max_trials`` and the power there when none below it does."""
    powers: dict[int, float] = {}

    def at(k: int) -> float:  # power at k steps of trials, each size computed once
        if k not in powers:
            powers[k] = exact_power(min(k * step, max_trials), p_discordant, margin, level)
        return powers[k]

    top = math.ceil(max_trials / step)
    # From the normal approximation (which falls short of the exact test's size), grow by a quarter until the
    # power is reached, then bisect between the last size short of it and the first that reaches it: each
    # exact power costs seconds at the sizes the paper's margins need.
    hi = min(top, max(1, math.ceil(normal_trials(p_discordant, margin, level, power) / step)))
    lo = 0
    while at(hi) < power:
        if hi == top:
            return min(hi * step, max_trials), at(hi)
        lo, hi = hi, min(top, max(hi + 1, math.ceil(1.25 * hi)))
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if at(mid) >= power:
            hi = mid
        else:
            lo = mid
    return min(hi * step, max_trials), at(hi)


def primary_plan(ensembles: Mapping[str, pd.DataFrame], members: Mapping[str, pd.DataFrame],
                 selection: Mapping[str, pd.DataFrame], *, margins: Mapping[str, float], level: float,
                 power: float, step: int, max_trials: int, max_violation: float) -> dict:
    """The family's plan, from the evaluate stage's cells at one alpha: ``ensembles`` (configuration key ->
    the full ensemble's cell), ``members`` (member controller -> cell) and their ``selection`` cells. Returns
    the record that the primary stream's jobs and table read: the best member, each contrast's measured
    discordances, the size, and each contrast's power (each event's exact) and agreement p at it."""
    import pandas as pd

    from hjcp.core.inference import agreement_p
    from hjcp.evaluate.cells import summarize
    from hjcp.evaluate.quality import best_member

    if not 1 <= len(ensembles) <= MAX_CONTRASTS:
        raise ValueError(f"the primary family holds 1 to {MAX_CONTRASTS} contrasts, got {len(ensembles)}")
    chosen_on = summarize(pd.concat([selection[c] for c in members], ignore_index=True)).set_index("controller")
    best = best_member(chosen_on.loc[list(members)].reset_index(), max_violation)
    m = len(ensembles)
    step_level = level / m  # Holm's strictest step: a contrast with this power there has at least it under Holm
    measured = {}
    reference = members[best].sort_values("trial")
    for key, cell in ensembles.items():
        cell = cell.sort_values("trial")
        if list(cell.trial) != list(reference.trial):
            raise ValueError(f"{key}: its cell and {best}'s hold different trials")
        n_eval = len(cell)
        # a discordance measured as 0 is planned at one trial in n_eval: the size stays finite and honest
        measured[key] = {e: max(discordance(cell, reference, e), 1 / n_eval) for e in EVENTS}
    # Each event at 1 - (1 - power) / 2, so that both reject with probability >= power (a union bound)
    per_event = 1 - (1 - power) / len(EVENTS)
    sizes = {e: plan_size(max(d[e] for d in measured.values()), margins[e], step_level, per_event, step=step,
                          max_trials=max_trials)[0] for e in EVENTS}
    n = max(sizes.values())
    contrasts = []
    for key, d in measured.items():
        powers = {e: exact_power(n, d[e], margins[e], step_level) for e in EVENTS}
        contrasts.append({"configuration": key, **{f"{e}_discordance": d[e] for e in EVENTS},
                          **{f"{e}_power": powers[e] for e in EVENTS},
                          # both events must reject: the family's power is at least 1 - the two misses
                          "power": max(0.0, 1 - sum(1 - p for p in powers.values())),
                          "agreement_p": max(agreement_p(n, margins[e]) for e in EVENTS)})
    return {"best_member": best, "trials": int(n), "level": float(level), "holm_strictest": step_level,
            "power_target": float(power), "margins": {e: float(margins[e]) for e in EVENTS},
            "measured_on": "evaluation trials", "sizes": {e: int(v) for e, v in sizes.items()},
            "max_trials": int(max_trials),
            "contrasts": contrasts}


def primary_table(plan: dict, ensembles: Mapping[str, pd.DataFrame], reference: pd.DataFrame) -> pd.DataFrame:
    """The family on the primary stream: per contrast, each event's difference (ensemble minus best member;
    success as a rate, so negative is worse) with its one-sided 95% bound, its p, the intersection-union p, the
    Holm-adjusted p, the planned power (a lower bound: one less both events' misses), the agreement p, and the
    verdict."""
    import pandas as pd

    from hjcp.core.inference import holm
    from hjcp.evaluate.subsets import paired_differences

    margins, n = plan["margins"], int(plan["trials"])
    reference = reference.sort_values("trial")
    if len(reference) != n:
        raise ValueError(f"the best member's primary cell holds {len(reference)} trials, the plan {n}")
    rows = []
    for contrast in plan["contrasts"]:
        key = contrast["configuration"]
        cell = ensembles[key].sort_values("trial")
        if list(cell.trial) != list(reference.trial):
            raise ValueError(f"{key}: its primary cell and the best member's hold different trials")
        _, columns = paired_differences(cell, reference, margins)
        rows.append({
            "configuration": key, "best_member": plan["best_member"], "trials": n,
            "violation": float(bad(cell, "violation").mean()), "best_violation": float(bad(reference, "violation").mean()),
            "success": float(1 - bad(cell, "success").mean()), "best_success": float(1 - bad(reference, "success").mean()),
            "violation_difference": columns["violation_difference"],
            "violation_bound": columns["violation_difference_high"],  # one-sided 95% upper bound
            "violation_p": columns["violation_p"],
            "success_difference": columns["success_difference"],
            "success_bound": columns["success_difference_low"],  # one-sided 95% lower bound
            "success_p": columns["success_p"],
            "p": max(columns["violation_p"], columns["success_p"]),
            "power": contrast["power"], "violation_power": contrast["violation_power"],
            "success_power": contrast["success_power"], "agreement_p": contrast["agreement_p"],
        })
    table = pd.DataFrame(rows)
    table.insert(table.columns.get_loc("p") + 1, "adjusted_p", holm(table.p.tolist()))
    table["verdict"] = np.where(table.adjusted_p <= plan["level"], "shown non-inferior", "not shown non-inferior")
    return table


def _p(value: float) -> str:
    return f"{value:.3g}" if value >= 1e-3 else f"{value:.1e}"


def primary_markdown(table: pd.DataFrame, plan: dict) -> str:
    m, level = len(table), plan["level"]
    v, s = plan["margins"]["violation"], plan["margins"]["success"]
    lines = [
        f"Primary comparison (fixed in the config before any data): the full ensemble in each of {m} "
        f"configurations against its best member ({plan['best_member']}, Table 2's rule on the selection "
        f"stream), at tables.alpha, on {plan['trials']} fresh paired trials of their own. Shown non-inferior: both "
        f"exact paired tests reject \"worse by {v:g} in violation or by {s:g} in success\" (intersection-union "
        f"p, the larger), Holm over the {m} contrasts at family-wise {level:g}. The size: the fewest trials at which "
        f"each test at {plan['holm_strictest']:.3g} (Holm's strictest step) has power "
        f">= {1 - (1 - plan['power_target']) / 2:g}, so both together >= {plan['power_target']:g}, when the "
        f"ensemble is as good as its best member, at the largest discordance measured on the "
        f"{plan['measured_on']}. Bounds: one-sided 95%. Power: of the contrast at its own measured discordances "
        "(a lower bound: 1 minus both tests' misses). Agreement p: the p if ensemble and member agreed on every "
        "trial (an ensemble better on some trials gets lower).",
        "",
        "| configuration | violation (best) | difference [bound] | p | success (best) | difference [bound] | p "
        "| p (IU) | adjusted p | power | agreement p | verdict |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in table.itertuples():
        lines.append(
            f"| {r.configuration} | {r.violation:.4f} ({r.best_violation:.4f}) | {r.violation_difference:+.4f} "
            f"[<= {r.violation_bound:+.4f}] | {_p(r.violation_p)} | {r.success:.4f} ({r.best_success:.4f}) "
            f"| {r.success_difference:+.4f} [>= {r.success_bound:+.4f}] | {_p(r.success_p)} | {_p(r.p)} "
            f"| {_p(r.adjusted_p)} | {r.power:.2f} | {_p(r.agreement_p)} | {r.verdict} |")
    shown = int((table.verdict == "shown non-inferior").sum())
    lines += ["", f"{shown} of {m} shown non-inferior (Holm, family-wise {level:g})."]
    weak = table[table.power < plan["power_target"]]
    if len(weak):
        capped = (f" (the stream stopped at primary.max_trials = {plan['max_trials']})"
                  if plan.get("max_trials") == plan["trials"] else "")
        lines.append(f"{len(weak)} of {m} contrasts have power below {plan['power_target']:g} at {plan['trials']} "
                     f"trials{capped}: their non-rejections say little.")
    return "\n".join(lines) + "\n"
