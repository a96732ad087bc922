"""Tables 1 and 2 of the paper, from per-trial cell outcomes: CSV, Markdown beside the paper, booktabs LaTeX."""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import jinja2
import numpy as np
import pandas as pd

from hjcp.evaluate.names import (configuration_label, ensemble_name, member_name, parse_configuration, parse_controller,
                                 subset_label)
from hjcp.evaluate.cells import summarize
from hjcp.core.files import atomic_write
from hjcp.core.paper import PAPER_TRIALS, TABLE1, TABLE2
from hjcp.safety.strategies import STRATEGIES

INTERVAL = "95% Wilson"

_latex = jinja2.Environment(
    loader=jinja2.PackageLoader("hjcp", "templates"),
    block_start_string="((*", block_end_string="*))",
    variable_start_string="((", variable_end_string="))",
    comment_start_string="((=", comment_end_string="=))",
    trim_blocks=True, lstrip_blocks=True, autoescape=False, undefined=jinja2.StrictUndefined,
)


def _rate(row, metric: str) -> str:
    return f"{row[f'{metric}_rate']:.3f} [{row[f'{metric}_low']:.3f}, {row[f'{metric}_high']:.3f}]"


def _q(q: float) -> str:
    return "inf" if math.isinf(q) else f"{q:.2f}"


def _cell_rows(cells: pd.DataFrame) -> dict[str, pd.Series]:
    return {row.controller: row for _, row in summarize(cells).iterrows()}


def _tex(key: str) -> str:
    return configuration_label(key).replace("_", r"\_")


def table1(cells: pd.DataFrame, quantiles: Mapping[int, float], seeds: Sequence[int], alpha: float, *,
           paper: bool = True, configurations: Sequence[str] = tuple(STRATEGIES),
           member_modes: Mapping[str, Mapping[int, float]] | None = None) -> pd.DataFrame:
    """Members under Algorithm 1, the full ensemble in each configuration, and pi_nom alone.

    ``configurations`` are keys of ``hjcp.evaluate.cells.configuration`` (a strategy, then a calibration mode's
    suffix: ``multiple``, ``multiple_joint``), in the order of the table's columns. ``member_modes`` adds each
    member in each mode other than the paper's that calibrates one member (``closed_loop_tested``), after the
    paper's member rows: mode -> seed -> q_hat. The paper's numbers sit beside its own mode only (its members,
    its ensemble configurations and pi_nom). ``paper=False`` (a system other than the paper's highway) leaves
    them empty.
    """
    summary, compare = _cell_rows(cells), paper
    full = subset_label(seeds)
    order = [(member_name(s), f"{s}", member_name(s), quantiles[s]) for s in seeds]
    order += [(member_name(s, mode), f"{s}, {mode}", None, qs[s])
              for mode, qs in (member_modes or {}).items() for s in seeds]
    order += [(ensemble_name(seeds, *parse_configuration(c)), f"ensemble {full} {configuration_label(c)}",
               f"ensemble_{c}", np.nan) for c in configurations]
    order += [("nominal", "pi_nom only", "nominal", np.nan)]
    rows = []
    for controller, label, paper_key, q_hat in order:
        if controller not in summary:
            raise ValueError(f"table1 needs the cell {controller!r}, which is missing")
        r = summary[controller]
        spec = parse_controller(controller) if controller != "nominal" else None
        strategy = spec.configuration if controller.startswith("ensemble") else None
        paper = TABLE1.get(paper_key, {}) if compare and paper_key and (full == "1-5" or paper_key == "nominal") else {}
        rows.append({
            "controller": controller, "label": label, "alpha": float(alpha), "trials": int(r.trials),
            **{k: r[k] for k in ("violation_rate", "violation_low", "violation_high",
                                 "success_rate", "success_low", "success_high", "safe_fraction")},
            "q_hat": q_hat,
            "paper_violation": paper.get("violation", np.nan), "paper_success": paper.get("success", np.nan),
            "paper_q_hat": paper.get("q_hat", np.nan), "strategy": strategy,
            "mode": spec.mode if spec is not None else None,
        })
    return pd.DataFrame(rows)


def table1_label(controller: str, label: str) -> str:
    """A Table 1 row's label where it stands alone: a member's (``3``, ``3, closed_loop_tested``) says it is one."""
    return label if controller.startswith(("ensemble", "nominal")) else f"member {label}"


def table1_markdown(t: pd.DataFrame) -> str:
    trials = int(t.trials.iloc[0])
    lines = [
        f"Table 1 (tab:single_comparison), alpha = {t.alpha.iloc[0]:g}: ours over {trials} trials per cell "
        f"({INTERVAL} intervals)" + (f", paper over {PAPER_TRIALS}." if t.paper_violation.notna().any() else
                                     "; the paper ran another system, so its columns are empty."),
        "",
        "| controller | violation (ours) | violation (paper) | success (ours) | success (paper) "
        "| q_hat (ours) | q_hat (paper) | steps on pi_safe |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for _, r in t.iterrows():
        lines.append(
            f"| {r.label} | {_rate(r, 'violation')} | {_paper(r.paper_violation)} | {_rate(r, 'success')} "
            f"| {_paper(r.paper_success)} | {'-' if np.isnan(r.q_hat) else _q(r.q_hat)} "
            f"| {_paper(r.paper_q_hat)} | {r.safe_fraction:.3f} |"
        )
    return "\n".join(lines) + "\n"


def _paper(v: float) -> str:
    return "-" if v is None or (isinstance(v, float) and np.isnan(v)) else f"{v:.2f}"


def _tex_ci(r, metric: str) -> str:
    rate, low, high = r[f"{metric}_rate"], r[f"{metric}_low"], r[f"{metric}_high"]
    return f"{rate:.2f} [{low:.2f}, {high:.2f}]"


def table1_latex(t: pd.DataFrame) -> str:
    """The paper's Table 1 in its own shape: its members (the paper's mode), the ensemble's configurations and
    pi_nom; the members in other modes are in the CSV and Markdown only."""
    from hjcp.safety.modes import PAPER_MODE

    if "mode" in t:
        t = t[~(t.controller.str.startswith("member") & (t["mode"] != PAPER_MODE))].reset_index(drop=True)
    columns = [{"violation": _tex_ci(r, "violation"), "success": _tex_ci(r, "success"),
                "q_hat": "-" if np.isnan(r.q_hat) else _q(r.q_hat)} for _, r in t.iterrows()]
    members = [{"label": r.label} for _, r in t.iterrows() if r.controller.startswith("member")]
    strategies = [_tex(s) for s in t.strategy if isinstance(s, str)]
    ensemble = t.label.iloc[len(members)].split()[1]
    return _latex.get_template("table1.tex.j2").render(
        columns=columns, members=members, ensemble=ensemble, ens_first=len(members) + 2, strategies=strategies,
        trials=int(t.trials.iloc[0]), alpha=f"{t.alpha.iloc[0]:g}", interval=INTERVAL,
    )


BEST_RULE = ("best: the member with the highest success among those with violation <= {max_violation:g} "
             "(else the lowest violation), chosen on {trials} selection trials disjoint from the reported ones")


def table2(cells: pd.DataFrame, selection: pd.DataFrame, subsets: Sequence[Sequence[int]], alpha: float,
           max_violation: float = 0.05, *, paper: bool = True,
           configurations: Sequence[str] = tuple(STRATEGIES)) -> pd.DataFrame:
    """Per subset: members' mean +- std, one best member, and the ensemble in each configuration (a strategy
    and a calibration mode, keyed as in ``table1``), in that order.

    ``paper=False`` (a system other than the paper's highway) leaves the paper's columns empty.

    The best member is chosen by ``hjcp.evaluate.quality.best_member`` on ``selection``
    (the same members on disjoint trials), and both of its rates are then read
    from ``cells``, so neither column is an oracle's pick on the reported trials.
    """
    from hjcp.evaluate.quality import best_member

    summary, chosen_on = _cell_rows(cells), summarize(selection)
    rows = []
    for seeds in subsets:
        label = subset_label(seeds)
        names = [member_name(s) for s in seeds]
        missing = [n for n in names if n not in set(chosen_on.controller)]
        if missing:
            raise ValueError(f"table2: no selection cells for {missing}")
        best = summary[best_member(chosen_on.set_index("controller").loc[names].reset_index(), max_violation)]
        members = [summary[n] for n in names]
        row = {"subset": label, "alpha": float(alpha), "trials": int(members[0].trials),
               "selection_trials": int(chosen_on.trials.iloc[0]), "best_member": best.controller}
        for metric in ("violation", "success"):
            rates = np.array([m[f"{metric}_rate"] for m in members])
            row[f"{metric}_mean"] = rates.mean()
            row[f"{metric}_std"] = rates.std(ddof=1) if len(rates) > 1 else 0.0
            row[f"{metric}_best"] = best[f"{metric}_rate"]
            row[f"{metric}_best_low"], row[f"{metric}_best_high"] = best[f"{metric}_low"], best[f"{metric}_high"]
            for strategy in configurations:
                e = summary[ensemble_name(seeds, strategy)]
                row[f"{metric}_{strategy}"] = e[f"{metric}_rate"]
                row[f"{metric}_{strategy}_low"] = e[f"{metric}_low"]
                row[f"{metric}_{strategy}_high"] = e[f"{metric}_high"]
            published = TABLE2.get(label, {}).get(metric) if paper else None
            (pm, ps), pb, pmu, psi = published if published else ((np.nan, np.nan), np.nan, np.nan, np.nan)
            row.update({f"paper_{metric}_mean": pm, f"paper_{metric}_std": ps, f"paper_{metric}_best": pb})
            for strategy, value in (("multiple", pmu), ("single", psi)):
                if strategy in configurations:
                    row[f"paper_{metric}_{strategy}"] = value
            for strategy in configurations:
                row.setdefault(f"paper_{metric}_{strategy}", np.nan)  # the paper ran only its two, in its mode
        rows.append(row)
    return pd.DataFrame(rows).assign(max_violation=float(max_violation), strategies=",".join(configurations))


def _ci(r, key: str) -> str:
    return f"{r[key]:.3f} [{r[key + '_low']:.3f}, {r[key + '_high']:.3f}]"


def table2_markdown(t: pd.DataFrame) -> str:
    trials = int(t.trials.iloc[0])
    rule = BEST_RULE.format(max_violation=t.max_violation.iloc[0], trials=int(t.selection_trials.iloc[0]))
    paper = (f"paper over {PAPER_TRIALS} in parentheses" if t.paper_violation_mean.notna().any() else
             "the paper ran another system, so its parentheses are empty")
    out = [f"Table 2 (tab:ensemble_comparison), alpha = {t.alpha.iloc[0]:g}: ours over {trials} trials per "
           f"cell ({INTERVAL} intervals), {paper}. The {rule}; both tables report that one member per row.", ""]
    strategies = t.strategies.iloc[0].split(",")
    for metric in ("violation", "success"):
        out += [f"**{metric.capitalize()} rate**", "",
                "| members | mean ± std (ours) | best (ours) | "
                + " | ".join(f"ensemble {configuration_label(st)} (ours)" for st in strategies) + " |",
                "|---|---|---|" + "---|" * len(strategies)]
        for _, r in t.iterrows():
            p = lambda k: _paper(r[f"paper_{metric}_{k}"])
            out.append(
                f"| {r.subset} | {r[f'{metric}_mean']:.3f} ± {r[f'{metric}_std']:.3f} "
                f"({p('mean')} ± {p('std')}) | {_ci(r, f'{metric}_best')} {r.best_member} "
                f"({p('best')}) | " + " | ".join(f"{_ci(r, f'{metric}_{st}')} ({p(st)})" for st in strategies) + " |"
            )
        out.append("")
    return "\n".join(out)


def _tex_interval(r, key: str) -> str:
    return f"{r[key]:.2f} [{r[key + '_low']:.2f}, {r[key + '_high']:.2f}]"


def table2_latex(t: pd.DataFrame) -> str:
    keys = t.strategies.iloc[0].split(",")
    rows = []
    for _, r in t.iterrows():
        row = {"subset": r.subset, "best_member": r.best_member.removeprefix("member")}
        for metric in ("violation", "success"):
            row[f"{metric}_mean"] = f"{r[f'{metric}_mean']:.2f} $\\pm$ {r[f'{metric}_std']:.2f}"
            row[f"{metric}_best"] = _tex_interval(r, f"{metric}_best")
            row[f"{metric}_ensembles"] = [_tex_interval(r, f"{metric}_{st}") for st in keys]
        rows.append(row)
    rule = BEST_RULE.format(max_violation=t.max_violation.iloc[0], trials=int(t.selection_trials.iloc[0]))
    return _latex.get_template("table2.tex.j2").render(
        rows=rows, strategies=[_tex(k) for k in keys], trials=int(t.trials.iloc[0]), alpha=f"{t.alpha.iloc[0]:g}", interval=INTERVAL,
        rule=rule.replace("<=", r"$\le$"))


def write_table(stem: str | os.PathLike, frame: pd.DataFrame, markdown: str, latex: str) -> None:
    """``stem.csv``, ``stem.md`` and ``stem.tex``, each written atomically."""
    stem = Path(stem)
    atomic_write(stem.with_suffix(".csv"), lambda tmp: frame.to_csv(tmp, index=False, float_format="%.6g"))
    atomic_write(stem.with_suffix(".md"), lambda tmp: Path(tmp).write_text(markdown))
    atomic_write(stem.with_suffix(".tex"), lambda tmp: Path(tmp).write_text(latex))


def risk_markdown(t: pd.DataFrame) -> str:
    """The risk-controlled alpha table: the chosen alpha, the selection-stream violation, and on a fresh
    stream the violation, the success and Theorem 1's lower bound on P(safe)."""
    first = t.iloc[0]
    lines = [f"Risk-controlled alpha: Learn then Test for a trial violation <= epsilon = {first.epsilon:g} with "
             f"confidence 1 - delta = {1 - first.delta:g} (fixed-sequence exact binomial tests from the smallest "
             f"alpha up, {int(first.selection_trials)} selection trials), then Phase 2 on "
             f"{int(first.fresh_trials)} fresh trials. '-': no alpha it was tested at passed.", "",
             "| policy | mode | alpha | selection violation | fresh violation | fresh success | certified P(safe) >= |",
             "|---|---|---|---|---|---|---|"]
    for r in t.itertuples():
        if np.isnan(r.alpha):
            lines.append(f"| {r.policy} | {r.mode} | - | - | - | - | - |")
            continue
        lines.append(f"| {r.policy} | {r.mode} | {r.alpha:g} | {r.selection_violation:.4f} | "
                     f"{r.fresh_violation:.4f} | {r.fresh_success:.3f} | {r.certified_safe:.4f} |")
    return "\n".join(lines) + "\n"
