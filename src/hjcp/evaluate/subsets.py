"""Every ensemble of two or more members against its own members, at one alpha (all 26 subsets of five).

For each subset, each calibration mode computed from scores (``hjcp.safety.modes.score_modes``) and each
strategy, Algorithm 2 runs on the evaluation trials that the member cells use (common random numbers), and
each trial's outcome is kept. ``compare`` then sets each ensemble against its members' mean and against its
best member, chosen by Table 2's rule on the disjoint selection stream, with a paired test on the shared
trials: the ensemble is *non-inferior* when both exact tests of ``hjcp.core.inference.paired_noninferiority``
reject "worse by the margin or more" (its violation rate against the member's plus ``margins["violation"]``,
its failure to succeed against the member's plus ``margins["success"]``), after Benjamini-Hochberg's adjustment
over every subset, mode and strategy of the table (false discovery rate ``FAMILY_LEVEL``).

This family is *exploratory*: it reuses the evaluation trials and was not sized for power; each row's
agreement p (the p if ensemble and member agreed on every trial, ``agreement_p``) is printed beside it, since
at 1,000 trials and a margin of 0.005 it is 0.0425, so an ensemble no better than its member cannot pass. BH's
false discovery rate assumes positively dependent p-values, which rows sharing trials and members need not
be. The comparison that is sized to come out either way is the primary family, ``hjcp.evaluate.primary``.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import combinations

import numpy as np
import pandas as pd

from hjcp.core.conformal import wilson_interval

MARGINS = {"violation": 0.005, "success": 0.01}  # the config's subsets.margins by default
FAMILY_LEVEL = 0.05
# The paired differences' intervals: two-sided 90%, so that each end is the one-sided 95% bound of the one-sided
# tests (at 0.05) whose verdicts the tables print beside them.
INTERVAL = 0.90


def all_subsets(seeds: Sequence[int], min_size: int = 2) -> list[tuple[int, ...]]:
    """Every subset of ``seeds`` with at least ``min_size`` members, smallest first: 26 for five seeds."""
    seeds = sorted(int(s) for s in seeds)
    return [c for size in range(min_size, len(seeds) + 1) for c in combinations(seeds, size)]


def subset_jobs(seeds: Sequence[int], min_size: int = 2) -> list[tuple[int, int]]:
    """The (size, last) pairs that split ``all_subsets`` into jobs: one job per size and highest seed.

    A job then waits only for the members up to its highest seed, so the subsets without the member that
    trains last run while it trains."""
    seeds = sorted(int(s) for s in seeds)
    return [(size, last) for size in range(min_size, len(seeds) + 1) for last in seeds[size - 1:]]


def subsets_of_job(seeds: Sequence[int], size: int, last: int) -> list[tuple[int, ...]]:
    """The subsets of one job: ``size`` members of ``seeds`` whose highest seed is ``last``."""
    chosen = [c for c in all_subsets(seeds) if len(c) == int(size) and c[-1] == int(last)]
    if not chosen:
        raise ValueError(f"no subset of {int(size)} members of seeds {sorted(seeds)} ends with seed {last}")
    return chosen


def _rates(prefix: str, k_violated: int, k_success: int, n: int) -> dict:
    (v_lo, v_hi), (s_lo, s_hi) = wilson_interval(k_violated, n), wilson_interval(k_success, n)
    return {f"{prefix}violation": k_violated / n, f"{prefix}violation_low": v_lo, f"{prefix}violation_high": v_hi,
            f"{prefix}success": k_success / n, f"{prefix}success_low": s_lo, f"{prefix}success_high": s_hi}


def trial_bits(flags) -> str:
    """Per-trial booleans as one string of 0s and 1s, trial 0 first: how a subsets row keeps its outcomes."""
    return "".join("1" if bool(f) else "0" for f in flags)


def read_bits(text: str) -> np.ndarray:
    if not isinstance(text, str) or set(text) - {"0", "1"}:
        raise ValueError(f"per-trial outcomes must be a string of 0s and 1s, got {str(text)[:40]!r}")
    return np.frombuffer(text.encode(), dtype=np.uint8) == ord("1")


def paired_differences(candidate, reference, margins: dict) -> tuple[dict, dict]:
    """The paired tests of a candidate against a reference on the same trials (each a frame or mapping with
    per-trial ``violated`` and ``success`` booleans, trial by trial): per event, the test
    (``hjcp.core.inference.paired_noninferiority`` of violations, and of failures to succeed), and the columns
    that tables print, with success differences as candidate minus reference."""
    from hjcp.core.inference import paired_noninferiority

    bad = {"violation": lambda c: np.asarray(c["violated"], dtype=bool),
           "success": lambda c: ~np.asarray(c["success"], dtype=bool)}
    tests, columns = {}, {}
    for event, sign in (("violation", 1), ("success", -1)):
        t = tests[event] = paired_noninferiority(bad[event](candidate), bad[event](reference), margins[event],
                                                 confidence=INTERVAL)
        low, high = sorted((sign * t.low + 0.0, sign * t.high + 0.0))  # + 0.0: no negative zero
        columns.update({f"{event}_difference": sign * t.difference + 0.0, f"{event}_difference_low": low,
                        f"{event}_difference_high": high, f"{event}_p": t.p_value})
    return tests, columns


def known_outcomes(cells: dict, alpha: float, trials: int) -> dict:
    """The evaluate stage's cells as ``evaluate_subsets`` reuses them: ``{(subset, mode, strategy): (violated,
    success)}``, from ``{controller: cell frame}``, each checked to hold trials ``0 .. trials - 1`` at ``alpha``."""
    from hjcp.evaluate.names import parse_controller

    known = {}
    for controller, frame in cells.items():
        spec = parse_controller(controller)
        frame = frame.sort_values("trial")
        if list(frame.trial) != list(range(int(trials))) or not np.allclose(frame.alpha, float(alpha)):
            raise ValueError(f"{controller}: its cell does not hold trials 0..{trials - 1} at alpha {alpha:g}")
        known[(tuple(spec.members), spec.mode, spec.strategy)] = (frame.violated.astype(bool).tolist(),
                                                                  frame.success.astype(bool).tolist())
    return known


def _row(subset, mode, strategy, alpha, violated, success) -> dict:
    from hjcp.evaluate.names import subset_label

    n = len(violated)
    return {"subset": subset_label(subset), "size": len(subset), "mode": mode, "strategy": strategy,
            "alpha": float(alpha), "trials": n, **_rates("", int(sum(violated)), int(sum(success)), n),
            "violated_trials": trial_bits(violated), "success_trials": trial_bits(success)}


def evaluate_subsets(env, members: dict, scores: dict, subsets, alpha: float, x0, *, strategies, modes,
                     n_joint: int, joint_seed: int = 0, joints: dict | None = None, horizon: int | None = None,
                     closed_loop=None, known: dict | None = None) -> pd.DataFrame:
    """One row per (subset, mode, strategy): Algorithm 2's violation and success on the trials ``x0``, and
    each trial's outcome (``violated_trials``, ``success_trials``: ``trial_bits``). ``joints`` gives the
    JointCalibration of a subset (by its tuple of seeds) that has one already, so that an ensemble is
    calibrated jointly once in a run; the others get ``n_joint`` states of their own. A mode calibrated by
    rollouts (``closed_loop``) needs its ``ClosedLoopSettings``; it costs a calibration per subset. ``known``
    (``known_outcomes``) holds cells computed already on the same trials: they are read, not run again."""
    import torch

    from hjcp.safety.modes import MODES, joint_calibration, residuals
    from hjcp.safety.filters import EnsembleFilter
    from hjcp.core.rollout import simulate
    from hjcp.core.seeding import stream

    rows = []
    device = x0.device
    known = known or {}
    for subset in subsets:
        ensemble = [members[s] for s in subset]
        joint = (joints or {}).get(tuple(subset))
        missing = {mode: [st for st in strategies if (tuple(subset), mode, st) not in known] for mode in modes}
        if joint is None and any(MODES[mode].needs_joint and missing[mode] for mode in modes):  # the registry's say
            label_key = sum(1 << int(s) for s in subset)  # one joint-calibration stream per subset
            joint = joint_calibration(residuals(env, ensemble, n_joint,
                                                initial_generator=stream("subset-joint", joint_seed, label_key,
                                                                         device=device),
                                                pick_generator=stream("subset-joint-pick", joint_seed, label_key,
                                                                      device=device), horizon=horizon))
        for mode in modes:
            # Calibrated only for the cells that are not read from the evaluate stage.
            if missing[mode] and MODES[mode].closed_loop:
                if closed_loop is None:
                    raise ValueError(f"mode {mode!r} calibrates by rollouts: pass its ClosedLoopSettings")
                from hjcp.safety.closed_loop import closed_loop_quantiles

                record = closed_loop_quantiles(env, {s: members[s] for s in subset}, [alpha], closed_loop, mode=mode,
                                               joint=joint, horizon=horizon, device=device)[float(alpha)]
                qs = [float(record["q_hat"][str(s)]) for s in subset]
            elif missing[mode]:
                qs = MODES[mode]([scores[s] for s in subset], joint, alpha)
            for strategy in strategies:
                cell = (tuple(subset), mode, strategy)
                if cell in known:
                    rows.append(_row(subset, mode, strategy, alpha, *known[cell]))
                    continue
                with torch.inference_mode():
                    out = simulate(env, EnsembleFilter(ensemble, qs, strategy, env=env), x0)
                rows.append(_row(subset, mode, strategy, alpha, out.violated.tolist(), out.success.tolist()))
    return pd.DataFrame(rows)


def compare(ensembles: pd.DataFrame, member_cells: pd.DataFrame, selection_cells: pd.DataFrame,
            max_violation: float, margins: dict | None = None, level: float = FAMILY_LEVEL) -> pd.DataFrame:
    """Each ensemble row with its members' mean, its best member (Table 2's rule on the selection stream, both
    rates read from the evaluation cells) and the paired non-inferiority tests against that member."""
    from hjcp.core.inference import agreement_p, benjamini_hochberg, noninferiority_p_value
    from hjcp.evaluate.cells import summarize
    from hjcp.evaluate.names import member_name, parse_subset
    from hjcp.evaluate.quality import best_member

    margins = {**MARGINS, **(margins or {})}
    members = {r.controller: r for r in summarize(member_cells).itertuples()}
    per_trial = {name: cell.sort_values("trial") for name, cell in member_cells.groupby("controller")}
    chosen_on = summarize(selection_cells).set_index("controller")
    out = []
    for r in ensembles.itertuples(index=False):
        names = [member_name(s) for s in parse_subset(r.subset)]
        best = members[best_member(chosen_on.loc[names].reset_index(), max_violation)]
        trials = per_trial[best.controller]
        if len(trials) != r.trials or list(trials.trial) != list(range(int(r.trials))):
            raise ValueError(f"{r.subset}: its {r.trials} trials are not the best member's "
                             f"{len(trials)} trials 0..{len(trials) - 1}")
        row = {k: v for k, v in r._asdict().items() if k not in ("violated_trials", "success_trials")}
        row["mean_violation"] = float(np.mean([members[n].violation_rate for n in names]))
        row["mean_success"] = float(np.mean([members[n].success_rate for n in names]))
        row["best_member"] = best.controller
        row.update({f"best_{k}": getattr(best, f"{k}_rate") for k in ("violation", "success")})
        row.update(best_violation_low=best.violation_low, best_violation_high=best.violation_high,
                   best_success_low=best.success_low, best_success_high=best.success_high)
        tests, columns = paired_differences({"violated": read_bits(r.violated_trials),
                                             "success": read_bits(r.success_trials)}, trials, margins)
        for event, t in tests.items():
            row.update({f"{event}_difference": columns[f"{event}_difference"],
                        f"{event}_difference_low": columns[f"{event}_difference_low"],
                        f"{event}_difference_high": columns[f"{event}_difference_high"], f"{event}_margin": t.margin,
                        f"{event}_discordant": f"{t.worse}/{t.better}", f"{event}_p": t.p_value})
        row["noninferiority_p"] = noninferiority_p_value(list(tests.values()))
        row["agreement_p"] = max(agreement_p(int(r.trials), margins[e]) for e in tests)
        out.append(row)
    table = pd.DataFrame(out)
    # Exploratory: the false discovery rate over the family (Benjamini-Hochberg), not the family-wise error
    table["noninferiority_p_bh"] = benjamini_hochberg(table.noninferiority_p.to_numpy()) if len(table) else []
    table["non_inferior"] = table.noninferiority_p_bh <= level
    return table


def summary_markdown(table: pd.DataFrame) -> str:
    """Per mode and strategy: how many subsets are non-inferior to their best member after Benjamini-Hochberg
    (an exploratory family), and the rows with each difference's exact 90% interval (each end a one-sided 95%
    bound), p-value and its agreement p."""
    first = table.iloc[0]
    v_margin, s_margin = float(first.violation_margin), float(first.success_margin)
    lines = [f"Exploratory: all {table.subset.nunique()} ensembles of two or more members at alpha = {first.alpha:g}, "
             f"{int(first.trials)} trials each, paired with their best member on the same trials (the best member "
             "chosen by Table 2's rule on the selection stream). Differences are ensemble minus member with exact "
             "90% intervals, each end a one-sided 95% bound (the level of the one-sided tests); discordant: trials bad for the ensemble only / for the member only. Non-inferior: the "
             f"exact paired tests reject a violation rate higher by {v_margin:g} or more and a success rate lower "
             f"by {s_margin:g} or more (intersection-union: p is the larger of the two), at a false discovery "
             f"rate of {FAMILY_LEVEL:g} after Benjamini-Hochberg over all {len(table)} rows. Not sized for power: "
             f"the p of a row whose ensemble and member agree on every trial is {table.agreement_p.min():.3g} "
             "(an ensemble better on some trials gets lower); the sized comparison is the primary table.", "",
             "| mode | strategy | non-inferior after BH | smallest BH p | violation below the best member's "
             "| lower violation than the member mean |", "|---|---|---|---|---|---|"]
    for (mode, strategy), g in table.groupby(["mode", "strategy"], sort=False):
        lines.append(f"| {mode} | {strategy} | {int(g.non_inferior.sum())} of {len(g)} "
                     f"| {g.noninferiority_p_bh.min():.3g} "
                     f"| {int((g.violation < g.best_violation).sum())} of {len(g)} "
                     f"| {int((g.violation < g.mean_violation).sum())} of {len(g)} |")
    lines += ["", "| subset | mode | strategy | violation | best member | its violation | violation difference "
              "(discordant) | p | success | its success | success difference (discordant) | p | BH p "
              "| non-inferior |", "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in table.itertuples():
        lines.append(
            f"| {r.subset} | {r.mode} | {r.strategy} | {r.violation:.3f} | {r.best_member} | {r.best_violation:.3f} "
            f"| {r.violation_difference:+.3f} [{r.violation_difference_low:+.3f}, {r.violation_difference_high:+.3f}] "
            f"({r.violation_discordant}) | {r.violation_p:.3g} | {r.success:.3f} | {r.best_success:.3f} "
            f"| {r.success_difference:+.3f} [{r.success_difference_low:+.3f}, {r.success_difference_high:+.3f}] "
            f"({r.success_discordant}) | {r.success_p:.3g} | {r.noninferiority_p_bh:.3g} "
            f"| {'yes' if r.non_inferior else 'no'} |")
    return "\n".join(lines) + "\n"
