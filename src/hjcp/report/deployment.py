"""The deployment table: each member and the full ensemble in every calibration mode, side by side.

Per policy and mode at one alpha: the trial rates (Algorithm 1 or 2 on the evaluation trials), their paired
differences from the same policy in the paper's mode (the trials are shared), and the coverage at deployment,
(b), with its exact test at that alpha and over every alpha after Holm (``hjcp.evaluate.coverage``).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd

from hjcp.evaluate.cells import summarize
from hjcp.evaluate.coverage import holds_everywhere
from hjcp.evaluate.names import parse_controller
from hjcp.evaluate.subsets import paired_differences
from hjcp.safety.modes import PAPER_MODE, ordered


def latest_audits(summaries) -> pd.DataFrame:
    """Coverage summaries as one table, each policy, mode and strategy from the last summary that audits it: a
    mode that `all` audits at some alphas and the deployment target at every alpha (closed_loop_tested under
    ``evaluation.rollout_every_alpha: false``) keeps the deployment target's rows, so that each alpha and its
    Holm family count once."""
    kept, later = [], set()
    for summary in reversed(list(summaries)):
        keys = [tuple(k) for k in summary[["policy", "mode", "strategy"]].astype(str).to_numpy()]
        kept.insert(0, summary[[k not in later for k in keys]])
        later |= set(keys)
    return pd.concat(kept, ignore_index=True)


def deployment_table(cells: pd.DataFrame, coverage: pd.DataFrame, alpha: float, margins: dict) -> pd.DataFrame:
    """One row per controller of ``cells`` (each at ``alpha``), with its paper-mode twin's paired differences
    (``margins``: the non-inferiority margins of violation and success) and its coverage tests."""
    summary = summarize(cells).set_index("controller")
    trials = {name: cell.sort_values("trial") for name, cell in cells.groupby("controller")}
    coverage = coverage.assign(strategy=coverage.strategy.astype(object).fillna(""))  # a member's is empty
    held = holds_everywhere(coverage).set_index(["policy", "mode", "strategy"])
    at_alpha = coverage[np.isclose(coverage.alpha, alpha)]
    rows = []
    for name in summary.index:
        spec = parse_controller(name)
        base = replace(spec, mode=PAPER_MODE).name
        r = summary.loc[name]
        row = {"policy": base, "mode": spec.mode, "kind": spec.kind, "alpha": float(alpha), "trials": int(r.trials),
               **{f"{k}_{p}": r[f"{k}_{p}"] for k in ("violation", "success") for p in ("rate", "low", "high")}}
        twin = trials.get(base)
        if twin is None or spec.mode == PAPER_MODE:
            row.update({f"{event}_{column}": np.nan for event in ("violation", "success")
                        for column in ("difference", "difference_low", "difference_high", "p")})
        else:
            row.update(paired_differences(trials[name], twin, margins)[1])
        key = (base, spec.mode, spec.strategy or "")
        audit = at_alpha[(at_alpha.policy == base) & (at_alpha["mode"] == spec.mode)
                         & (at_alpha.strategy == key[2])]
        if len(audit):
            a = audit.iloc[0]
            row.update(deployed=a.deployed, deployed_n=int(a.deployed_n), deployed_p_holm=a.deployed_p_holm,
                       deployed_detectable=a.deployed_detectable)
        if key in held.index:
            row.update(alphas_tested=int(held.loc[key, "alphas"]), alphas_rejected=int(held.loc[key, "rejected"]))
        rows.append(row)
    table = pd.DataFrame(rows)
    rank = {m: i for i, m in enumerate(ordered(table["mode"]))}
    return table.sort_values(["kind", "policy", "mode"], key=lambda c: c.map(rank) if c.name == "mode" else c,
                             kind="stable", ignore_index=True)


def deployment_markdown(t: pd.DataFrame, margins: dict) -> str:
    first = t.iloc[0]
    lines = [f"Every calibration mode at alpha = {first.alpha:g}, {int(first.trials)} evaluation trials per cell "
             "(95% Wilson intervals). Differences: this mode minus the paper's mode of the same policy, paired on "
             "the shared trials, with exact 90% intervals, each end a one-sided 95% bound; p: the exact one-sided "
             "test of a violation higher by "
             f"{margins['violation']:g} or a success lower by {margins['success']:g} (small: not worse by that "
             "much). (b): coverage of the releasing bound at deployment and its Holm-adjusted exact p at this "
             "alpha; rejected: the alphas at which (b)'s test rejects coverage >= 1 - alpha after Holm.", "",
             "| policy | mode | violation | success | violation difference | p | success difference | p | (b) | "
             "(b) p | rejected |", "|---|---|---|---|---|---|---|---|---|---|---|"]

    def diff(r, event):
        if np.isnan(r[f"{event}_difference"]):
            return "-", "-"
        return (f"{r[f'{event}_difference']:+.3f} [{r[f'{event}_difference_low']:+.3f}, "
                f"{r[f'{event}_difference_high']:+.3f}]", f"{r[f'{event}_p']:.3g}")

    for _, r in t.iterrows():
        v, vp = diff(r, "violation")
        s, sp = diff(r, "success")
        b = "-" if np.isnan(r.get("deployed", np.nan)) else f"{r.deployed:.3f} ({int(r.deployed_n)})"
        bp = "-" if np.isnan(r.get("deployed_p_holm", np.nan)) else f"{r.deployed_p_holm:.3g}"
        rejected = "-" if np.isnan(r.get("alphas_tested", np.nan)) else \
            f"{int(r.alphas_rejected)} of {int(r.alphas_tested)}"
        lines.append(f"| {r.policy} | {r['mode']} | {r.violation_rate:.3f} [{r.violation_low:.3f}, "
                     f"{r.violation_high:.3f}] | {r.success_rate:.3f} [{r.success_low:.3f}, {r.success_high:.3f}] "
                     f"| {v} | {vp} | {s} | {sp} | {b} | {bp} | {rejected} |")
    return "\n".join(lines) + "\n"
