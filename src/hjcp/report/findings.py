"""The findings of a run: each claim of the results section as a sentence generated from the run's tables,
worded by the test behind it.

The wording follows what each test can show:

- a test that rejects: "rejected at k of m alphas (Holm, family-wise 0.05)";
- a test that does not: "not rejected at any of m alphas; the test detects a shortfall of d with 80% power";
- a non-inferiority family: "shown non-inferior within margin (adjusted p = ...)" or "not shown non-inferior
  (adjusted p = ...; a tie with the member would get p = ...)";
- "holds" only for a guarantee whose conditions the run meets by construction: Theorem 1's certificate on
  fresh trials, Learn then Test's exact fixed-sequence test (each at its stated confidence); never for a
  non-rejection;
- a rate with no test behind it is reported as a rate with its 95% interval, and nothing is said beyond it.

``findings(folder)`` reads a results folder (or a reference folder laid out alike) and returns the sections in
order; ``findings_markdown`` writes ``results/findings.md``. The same text, from the reference run kept in the
repository, is the README's results block (``readme_block``; ``python -m hjcp.report.findings --readme``).
"""

from __future__ import annotations

import json
import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from typing import TYPE_CHECKING

from hjcp.core.files import atomic_write
from hjcp.evaluate.coverage import TEST_LEVEL, TEST_POWER
from hjcp.safety.modes import PAPER_MODE

if TYPE_CHECKING:  # pandas only where a function needs it: the plan (and so every job) reads the constants
    import pandas as pd

# The audit's family-wise level and the power its detectable shortfall is quoted at (the primary family's level is
# its plan's, the exploratory family's its table's).
LEVEL, POWER = TEST_LEVEL, TEST_POWER

# Where each table lives in a results folder (and in a reference folder).
SOURCES = {"table1": "tables/table1.csv", "coverage": "coverage/summary.csv", "certify": "certify/summary.csv",
           "risk": "tables/risk.csv", "primary": "tables/primary.csv", "primary_plan": "primary/plan.json",
           "subsets": "tables/subsets.csv"}


@dataclass
class Section:
    title: str
    sentences: list[str] = field(default_factory=list)
    readme: bool = True  # in the README's results block (the certificates are its Table 1's column)


# -- the wording, one function per kind of claim (each unit-tested on synthetic verdicts) --------------------

def _alphas(m: int) -> str:
    return "the one alpha" if m == 1 else f"any of {m} alphas"


def audit_sentence(name: str, alphas: int, rejected: int, detectable: float | None, alpha: float) -> str:
    """One policy's coverage audit where the filter acts, over the alphas its (b) test ran at."""
    if rejected > 0:
        return (f"{name}: coverage >= 1 - alpha rejected at {rejected} of {alphas} alphas "
                f"(Holm over the policy's alphas, family-wise {LEVEL:g}).")
    power = (f"; the test detects a shortfall of {detectable:.3f} with {POWER:.0%} power at alpha {alpha:g}"
             if detectable is not None and np.isfinite(detectable) else
             f"; too few states at alpha {alpha:g} for it to detect any shortfall with {POWER:.0%} power")
    return f"{name}: not rejected at {_alphas(alphas)}{power}."


def noninferiority_sentence(name: str, verdict: bool, adjusted_p: float, tie_p: float) -> str:
    """One contrast of a confirmatory non-inferiority family (its margins and member named once, in its head)."""
    if verdict:
        return f"{name}: shown non-inferior within the margins (adjusted p = {_p(adjusted_p)})"
    return (f"{name}: not shown non-inferior (adjusted p = {_p(adjusted_p)}; one agreeing with its member on every "
            f"trial would get p = {_p(tie_p)})")


def certificate_sentence(name: str, bound: float, trials: int, delta: float) -> str:
    """Theorem 1 on fresh trials: a guarantee whose conditions (i.i.d. fresh initial states, a fixed
    controller) the run meets by construction."""
    return (f"{name}: P(safe) >= {bound:.4f} holds with confidence {1 - delta:g} "
            f"(Theorem 1 on {trials:,} fresh trials).")


def risk_sentence(policy: str, alpha: float | None, epsilon: float, delta: float, fresh_violation: float | None,
                  certified: float | None, trials: int | None) -> str:
    """Learn then Test's chosen alpha: its exact fixed-sequence test controls the trial violation."""
    if alpha is None or not np.isfinite(alpha):
        return f"{policy}: no alpha it was tested at passed Learn then Test at epsilon = {epsilon:g}."
    out = f"{policy}: alpha = {alpha:g}, where trial violation <= {epsilon:g} holds with confidence {1 - delta:g}"
    if fresh_violation is not None and np.isfinite(fresh_violation):
        out += f"; on {trials:,} fresh trials, violation {fresh_violation:.4f}"
        if certified is not None and np.isfinite(certified):
            out += f" and P(safe) >= {certified:.4f} (Theorem 1, the same confidence)"
    return out + "."


def exploratory_sentence(shown: int, rows: int, level: float, tie_p: float) -> str:
    return (f"Exploratory (every subset, mode and strategy, on the evaluation trials): {shown} of {rows} shown "
            f"non-inferior to their best member (Benjamini-Hochberg at {level:g}); a tie with the member gets "
            f"p = {_p(tie_p)} at this size, where the k-th smallest of the {rows} p-values must be at most "
            f"{level:g} x k / {rows}.")


def _p(v: float) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return f"{v:.3g}" if v >= 1e-3 else f"{v:.1e}"


def _interval(rate: float, low: float, high: float) -> str:
    return f"{rate:.3f} [{low:.3f}, {high:.3f}]"


# -- the sections ---------------------------------------------------------------------------------------------

def _read(folder: Path, key: str, only=None) -> pd.DataFrame | None:
    """The table ``key`` of ``folder``, or None where it is missing (or not in ``only``, relative paths)."""
    import pandas as pd

    path = folder / SOURCES[key]
    if only is not None and SOURCES[key] not in only:
        return None
    return pd.read_csv(path) if path.is_file() else None


def _mode_name(mode) -> str:
    return "the paper's mode" if mode == PAPER_MODE else f"`{mode}`"


def _is_member(controller: str) -> bool:
    return controller.startswith("member")


def table1_section(t: pd.DataFrame) -> Section:
    """Table 1's rates at tables.alpha: pi_nom against the members, with intervals only (no test)."""
    alpha, trials = float(t.alpha.iloc[0]), int(t.trials.iloc[0])
    s = Section(f"Table 1 at alpha = {alpha:g} ({trials:,} trials per controller, 95% Wilson intervals)")
    nominal = t[t.controller == "nominal"]
    members = t[t.controller.map(_is_member)]
    if len(nominal):
        n = nominal.iloc[0]
        s.sentences.append(f"pi_nom alone violates in {_interval(n.violation_rate, n.violation_low, n.violation_high)} "
                           "of trials.")
    for mode, g in members.groupby(members["mode"].fillna(PAPER_MODE), sort=False):
        worst = g.loc[g.violation_rate.idxmax()]
        sentence = (f"The members in {_mode_name(mode)} violate in {g.violation_rate.min():.3f} to "
                    f"{g.violation_rate.max():.3f} (the highest, {_controller_label(worst.controller)}: "
                    f"{_interval(worst.violation_rate, worst.violation_low, worst.violation_high)})")
        if len(nominal):
            below = bool((g.violation_high < nominal.iloc[0].violation_low).all())
            sentence += ("; every one's 95% interval lies below pi_nom's (intervals only, no test)" if below else
                         "; not every one's 95% interval lies below pi_nom's (intervals only, no test)")
        s.sentences.append(sentence + ".")
    return s


def _subset(members) -> str:
    from hjcp.evaluate.names import subset_label

    return subset_label(members)


def _join(items: list[str]) -> str:
    items = list(items)
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def _counts(values: list[int]) -> str:
    return _join([str(v) for v in values])


def _group_name(kind: str, mode: str, owners: list[str]) -> str:
    """``members 1, 2 and 3 in the paper's mode``, ``ensemble 1-5 `multiple` and `single` in `joint```."""
    if kind == "member":
        who = "members" if len(owners) > 1 else "member"  # prose, not a controller's name
        return f"{who} {_join(owners)} in {_mode_name(mode)}"
    return f"{_join(owners)} in {_mode_name(mode)}"


def coverage_section(c: pd.DataFrame, alpha: float) -> Section:
    """The audit's (b) test where the filter acts: per policy, over the alphas it was tested at, grouped by
    mode (the paper's first) and kind (members, then ensembles)."""
    from hjcp.evaluate.names import parse_controller
    from hjcp.safety.modes import MODES

    s = Section("The bound where the filter acts (coverage audit (b): one deployed x_next per trial where pi_nom "
                "acted, exact one-sided test of coverage >= 1 - alpha)")
    tested = c[c.deployed_n > 0]
    groups: dict = {}
    for (policy, mode, strategy), g in tested.groupby(["policy", "mode", "strategy"], sort=False, dropna=False):
        spec = parse_controller(policy)
        kind = spec.kind
        at = g[np.isclose(g.alpha, alpha)]
        strategy = spec.strategy if kind != "member" else None  # the policy's own, whatever the column holds
        owner = (str(spec.members[0]) if kind == "member" else
                 f"ensemble {_subset(spec.members)}" + (f" `{strategy}`" if strategy else ""))
        key = (list(MODES).index(mode) if mode in MODES else len(MODES), kind != "member", mode, kind)
        groups.setdefault(key, []).append((spec.members, owner, len(g), int(g.deployed_rejected.sum()),
                                           float(at.deployed_detectable.iloc[0]) if len(at) else None))
    for (_, _, mode, kind), entries in sorted(groups.items(), key=lambda item: item[0][:2]):
        entries.sort(key=lambda e: e[0])
        for verdict in (True, False):  # the rejected, then the others, each as one sentence
            part = [e for e in entries if (e[3] > 0) == verdict]
            if not part:
                continue
            name = _group_name(kind, mode, [e[1] for e in part])
            if (kind != "member" and len(part) > 1 and len({e[1].split(" `")[0] for e in part}) == 1
                    and all(" `" in e[1] for e in part)):
                name = f"{part[0][1].split(' `')[0]} " + _join([e[1].split(' ', 2)[2] for e in part]) + \
                    f" in {_mode_name(mode)}"
            s.sentences.append(_group_sentence(name, [e[2] for e in part], [e[3] for e in part],
                                               [e[4] for e in part], alpha))
    untested = sorted(set(c.policy + "|" + c["mode"]) - set(tested.policy + "|" + tested["mode"]))
    if untested:
        k = len(untested)
        s.sentences.append(f"{k} {'policy' if k == 1 else 'policies'} never handed control to pi_nom at any "
                           f"alpha, so (b) has nothing to test for {'it' if k == 1 else 'them'}.")
    return s


def _group_sentence(name: str, alphas: list[int], rejected: list[int], detectable: list[float | None],
                    alpha: float) -> str:
    """``audit_sentence`` for several policies with one verdict: all rejected somewhere, or none anywhere."""
    if len(alphas) == 1:
        return audit_sentence(name, alphas[0], rejected[0], detectable[0], alpha)
    ms = sorted(set(alphas))
    if all(k > 0 for k in rejected):
        of = f"of {ms[0]} alphas respectively" if len(ms) == 1 else f"of {_counts(alphas)} alphas respectively"
        return (f"{name}: coverage >= 1 - alpha rejected at {_counts(rejected)} {of} (Holm over each policy's "
                f"alphas, family-wise {LEVEL:g}).")
    tested = _alphas(ms[0]) if len(ms) == 1 else f"any of the {ms[0]} to {ms[-1]} alphas each was tested at"
    d = [x for x in detectable if x is not None and np.isfinite(x)]
    if len(d) == len(detectable):
        scale = f"{min(d):.3f}" if np.isclose(min(d), max(d), atol=5e-4) else f"{min(d):.3f} to {max(d):.3f}"
        power = f"; the tests detect a shortfall of {scale} with {POWER:.0%} power at alpha {alpha:g}"
    else:  # a policy without enough states at alpha: say so rather than lend it the others' power
        power = (f"; at alpha {alpha:g}, {len(detectable) - len(d)} of them had too few states to detect any "
                 f"shortfall with {POWER:.0%} power" + (f", the others a shortfall of {min(d):.3f} to {max(d):.3f}"
                                                         if d else ""))
    return f"{name}: not rejected at {tested}{power}."


def largest_certificates(c: pd.DataFrame, alpha: float) -> pd.DataFrame:
    """The certificates at ``alpha`` (every row where the summary has no alpha), on the largest N_cert."""
    rows = c[np.isclose(c.alpha, alpha)] if "alpha" in c else c
    return rows[rows.n_cert == rows.n_cert.max()] if len(rows) else rows


def certificate_section(c: pd.DataFrame, alpha: float, delta: float) -> Section:
    rows = largest_certificates(c, alpha)
    s = Section(f"Phase 2 at alpha = {alpha:g} (Theorem 1's lower bound on P(safe), on fresh trials)", readme=False)
    for r in rows.itertuples():
        s.sentences.append(certificate_sentence(_controller_label(r.policy), float(r.lower_bound), int(r.n_cert),
                                                float(getattr(r, "delta", delta))))
    return s


def _controller_label(controller: str) -> str:
    from hjcp.evaluate.names import parse_controller

    if controller == "nominal":
        return "pi_nom"
    spec = parse_controller(controller)
    if spec.kind == "member":
        return f"member {spec.members[0]}" + ("" if spec.mode == PAPER_MODE else f" in `{spec.mode}`")
    return f"ensemble {_subset(spec.members)} `{spec.strategy}` in {_mode_name(spec.mode)}"


def risk_section(r: pd.DataFrame) -> Section:
    import pandas as pd

    s = Section("Risk-controlled alpha (Learn then Test: exact fixed-sequence tests from the smallest alpha up; then "
                "Phase 2 on fresh trials)", readme=False)
    none = [row for row in r.itertuples() if pd.isna(row.alpha)]
    for row in r.itertuples():
        alpha = None if pd.isna(row.alpha) else float(row.alpha)
        if alpha is None and len(none) > 1:
            continue
        s.sentences.append(risk_sentence(
            _controller_label(row.policy) if row.policy != "members" else "members", alpha, float(row.epsilon),
            float(row.delta), None if alpha is None else float(row.fresh_violation),
            None if alpha is None else float(row.certified_safe), int(row.fresh_trials)))
    if len(none) > 1:
        names = [_controller_label(row.policy) if row.policy != "members" else "members" for row in none]
        s.sentences.append(f"{_join(names)}: no alpha each was tested at passed Learn then Test at epsilon = "
                           f"{float(none[0].epsilon):g}.")
    return s


def primary_section(t: pd.DataFrame, plan: dict) -> Section:
    if not len(t):
        raise ValueError("the primary table has no contrasts")
    m, level, margins = len(t), float(plan["level"]), plan["margins"]
    shown = int((t.verdict == "shown non-inferior").sum())
    best = plan["best_member"]
    s = Section(f"The primary comparison (fixed before any data; {int(plan['trials']):,} fresh paired trials)")
    target, tie = float(plan.get("power_target", POWER)), float(t.agreement_p.max())
    strictest = float(plan.get("holm_strictest", level / m))
    least = math.floor(float(t.power.min()) * 100) / 100  # rounded down: "0.80 or more" is never 0.7996
    head = (f"{shown} of {m} configurations of the full ensemble shown non-inferior to its best member, "
            f"{_controller_label(best)}, within {margins['violation']:g} in violation and {margins['success']:g} in "
            f"success (Holm, family-wise {level:g}). Planned at the discordances of the evaluation trials, each "
            f"contrast's power at this size is {least:.2f} or more, and an ensemble agreeing with its member on "
            f"every trial would get p = {_p(tie)} against Holm's strictest threshold {strictest:.3g}")
    weak = t[t.power < target]
    if weak.empty and tie <= strictest:
        head += (f": a contrast whose ensemble is exactly as good as its member is shown non-inferior with "
                 f"probability at least {least:.2f}.")
    else:
        reasons = []
        if len(weak):
            reasons.append(f"{_join([f'`{c}`' for c in weak.configuration])} {'has' if len(weak) == 1 else 'have'} "
                           f"power below {target:g}")
        if tie > strictest:
            reasons.append("even full agreement cannot reach Holm's strictest threshold")
        head += f": {'; '.join(reasons)}, so those non-rejections say little."
    s.sentences.append(head)
    for r in t.itertuples():
        s.sentences.append(noninferiority_sentence(
            f"`{r.configuration}`", r.verdict == "shown non-inferior", float(r.adjusted_p), float(r.agreement_p))
            + f"; violation {r.violation_difference:+.4f} (one-sided 95% bound {r.violation_bound:+.4f}), success "
            f"{r.success_difference:+.4f} (bound {r.success_bound:+.4f}).")
    return s


def subsets_section(t: pd.DataFrame, level: float = LEVEL) -> Section:
    s = Section("Every subset (exploratory)")
    s.sentences.append(exploratory_sentence(int(t.non_inferior.sum()), len(t), level, float(t.agreement_p.min())))
    return s


def findings(folder: str | os.PathLike, only=None) -> list[Section]:
    """The sections of a run's findings, from whichever of its tables exist (Table 1 is required); ``only``
    (paths relative to ``folder``) limits them to those a job declared."""
    folder = Path(folder)
    only = None if only is None else {Path(p).as_posix() for p in only}
    read = lambda key: _read(folder, key, only)  # noqa: E731
    t1 = read("table1")
    if t1 is None:
        raise FileNotFoundError(f"{folder}: no {SOURCES['table1']}; is it a results folder of a finished run?")
    if not len(t1):
        raise ValueError(f"{folder / SOURCES['table1']}: no rows")
    alpha = float(t1.alpha.iloc[0])
    sections = [table1_section(t1)]
    if (c := read("coverage")) is not None:
        sections.append(coverage_section(c, alpha))
    plan_path = folder / SOURCES["primary_plan"]
    if (p := read("primary")) is not None:
        if not plan_path.is_file() or (only is not None and SOURCES["primary_plan"] not in only):
            raise FileNotFoundError(f"{folder}: {SOURCES['primary']} without its plan, {SOURCES['primary_plan']}")
        sections.append(primary_section(p, json.loads(plan_path.read_text())))
    if (t := read("subsets")) is not None and len(t):
        sections.append(subsets_section(t))
    if (c := read("certify")) is not None:
        sections.append(certificate_section(c, alpha, 0.05))
    if (r := read("risk")) is not None and len(r):
        sections.append(risk_section(r))
    return sections


def findings_markdown(sections: list[Section], heading: str = "#") -> str:
    lines = []
    for s in sections:
        lines += [f"{heading}# {s.title}", ""] + [f"- {x}" for x in s.sentences] + [""]
    return "\n".join(lines)


def findings_job(tables, out_md, *, root, title: str = "Findings") -> None:
    """``out_md``: the findings of the results folder ``root`` from its ``tables`` (paths under ``root``)."""
    sections = findings(root, [Path(t).relative_to(root) for t in tables])
    text = f"# {title}\n\nEach sentence is generated from this run's tables (`hjcp.report.findings`).\n\n"
    text += findings_markdown(sections)
    atomic_write(out_md, lambda tmp: Path(tmp).write_text(text))
    print(text)


# -- the reference run and the README's results block ---------------------------------------------------------

BEGIN = ("<!-- results: generated from the reference run by `python -m hjcp.report.findings --readme README.md "
         "reference/highway`; edits here are overwritten -->")
END = "<!-- end of results -->"
RUN_FILE = "run.yaml"  # the reference run's commit, config, machine and command


def job_seconds(results: str | os.PathLike) -> dict[str, float]:
    """Seconds of the jobs of a run by stage (its ``benchmarks/`` folder, Snakemake's ``s`` column), the
    stage being the benchmark's folder (``train``, ``eval``, ...) or, at the top, its name."""
    import csv

    out: dict[str, float] = {}
    root = Path(results) / "benchmarks"
    for path in sorted(root.rglob("*.tsv")):
        with path.open() as f:
            row = next(csv.DictReader(f, delimiter="\t"))
        stage = path.relative_to(root).parts[0] if len(path.relative_to(root).parts) > 1 else path.stem
        out[stage] = out.get(stage, 0.0) + float(row["s"])
    return {stage: round(s, 1) for stage, s in sorted(out.items(), key=lambda kv: -kv[1])}


def make_reference(results: str | os.PathLike, out: str | os.PathLike, *, commit: str, command: str,
                   config: dict, rate: str | None = None, wall: str | None = None,
                   tables: dict[str, str] | None = None, stages=None) -> list[Path]:
    """Copy a finished run's tables (``tables``, name -> path under ``results``, the first required; default
    ``SOURCES`` and ``hjcp.report.compare.TABLES``, Table 1 required) into the reference folder ``out``, with
    ``run.yaml``: the run's commit, command, config and machine, the wall time its user measured (``wall``) and
    its jobs' seconds by stage (only ``stages``, if given: a target's own)."""
    import shutil

    from hjcp.report.compare import TABLES
    from hjcp.report.page import machine

    results, out = Path(results), Path(out)
    tables = tables or {**SOURCES, **TABLES}
    required = tables.get("table1", next(iter(tables.values())))
    written = []
    for relative in sorted(set(tables.values())):
        source = results / relative
        if source.is_file():
            target = out / relative
            target.parent.mkdir(parents=True, exist_ok=True)
            atomic_write(target, lambda tmp, source=source: shutil.copyfile(source, tmp))
            written.append(target)
    if not (out / required).is_file():
        raise FileNotFoundError(f"{results}: no {required}; is it a results folder of a finished run?")
    run = {"commit": commit, "command": command, "machine": machine(), "config": config}
    if rate:
        run["machine"]["bench_train"] = rate
    if wall:
        run["wall"] = wall
    if (results / "benchmarks").is_dir():
        run["job_seconds"] = {k: v for k, v in job_seconds(results).items() if stages is None or k in stages}
    atomic_write(out / RUN_FILE, lambda tmp: Path(tmp).write_text(yaml.safe_dump(run, sort_keys=False, width=100)))
    return written + [out / RUN_FILE]


def _certificates(folder: Path, alpha: float) -> dict[str, float]:
    c = _read(folder, "certify")
    if c is None or not len(c):
        return {}
    c = largest_certificates(c, alpha)
    return dict(zip(c.policy, c.lower_bound))


def table1_block(folder: str | os.PathLike) -> str:
    """Table 1 as the README shows it: rates with 95% Wilson intervals, q_hat, Phase 2's bound where the run
    certified that controller, and the paper's rates."""
    import pandas as pd

    from hjcp.report.tables import table1_label

    folder = Path(folder)
    t = pd.read_csv(folder / SOURCES["table1"])
    certified = _certificates(folder, float(t.alpha.iloc[0]))
    lines = ["| controller | violation | success | q_hat | Phase 2 bound | paper: violation / success |",
             "|---|---|---|---|---|---|"]
    for r in t.itertuples():
        q = "-" if pd.isna(r.q_hat) else ("inf" if math.isinf(r.q_hat) else f"{r.q_hat:.2f}")
        bound = f"{certified[r.controller]:.4f}" if r.controller in certified else "-"
        paper = ("-" if pd.isna(r.paper_violation) else f"{r.paper_violation:.2f} / {r.paper_success:.2f}")
        lines.append(f"| {table1_label(r.controller, r.label)} | {_interval(r.violation_rate, r.violation_low, r.violation_high)} | "
                     f"{_interval(r.success_rate, r.success_low, r.success_high)} | {q} | {bound} | {paper} |")
    return "\n".join(lines) + "\n"


def readme_block(reference: str | os.PathLike) -> str:
    """The README's results block, from a reference folder: where the run comes from, Table 1, the findings."""
    reference = Path(reference)
    run = yaml.safe_load((reference / RUN_FILE).read_text())
    t = findings(reference)
    head = run_header(run)
    seconds = run.get("job_seconds") or {}
    if seconds:
        total = sum(seconds.values())
        head += (f"; {total:,.0f} job-seconds, of which training {seconds.get('train', 0):,.0f} (by stage in "
                 f"`{(reference / RUN_FILE).as_posix()}`)")
    head += (f". Its tables are kept in `{reference.as_posix()}`; `hjcp compare results {reference.as_posix()}` "
             f"tests whether a run of yours differs from it (Table 1's and the primary family's rates). A fresh "
             f"run writes the same sentences from its own tables to `results/findings.md`.")
    lines = [BEGIN, "", head, ""]
    for i, section in enumerate(x for x in t if x.readme):
        lines += [f"#### {section.title}", ""] + ([table1_block(reference)] if i == 0 else [])
        lines += [f"- {x}" for x in section.sentences] + [""]
    lines += ["A run's `results/findings.md` adds each certificate and risk-controlled alpha as a sentence.", "", END]
    return "\n".join(lines)


def run_header(run: dict) -> str:
    """Where a reference run comes from, as its ``run.yaml`` says: the command, the commit, the machine and the
    wall time its user measured (a block's first sentence, without its full stop)."""
    m = run["machine"]
    rate = f", `hjcp bench train` {m['bench_train']}" if m.get("bench_train") else ""
    head = (f"From `{run['command']}` at commit {run['commit'][:7]} (`config.yaml`), on {m['cpu']} "
            f"({m['cores']} cores{rate}), torch {m['torch']}")
    return head + (f": {run['wall']}" if run.get("wall") else "")


def replace_block(text: str, make_block, begin: str = BEGIN, end: str = END, what: str = "the README") -> str:
    """``text`` with what lies between its ``begin`` and ``end`` markers, the markers included, replaced by
    ``make_block()`` (which carries them), called once the markers are found."""
    start, stop = text.find(begin), text.find(end)
    if start < 0 or stop < start:
        raise ValueError(f"{what} has no results block (its BEGIN and END markers)")
    return text[:start] + make_block() + text[stop + len(end):]


def update_readme(text: str, reference: str | os.PathLike) -> str:
    """``text`` with its results block (between ``BEGIN`` and ``END``) regenerated from ``reference``."""
    return replace_block(text, lambda: readme_block(reference))


def regenerate(page: str | os.PathLike, reference, update, check: bool, command: str) -> int:
    """Write ``update(page's text)``, its block from ``reference``, over ``page``; with ``check``, only compare:
    1 (and the ``command`` that regenerates it) where the page is not what ``update`` gives."""
    old = Path(page).read_text()
    new = update(old)
    if check:
        if new != old:
            print(f"{page}: its results block is not what {reference} generates; run {command}", file=sys.stderr)
            return 1
        return 0
    atomic_write(page, lambda tmp: Path(tmp).write_text(new))
    return 0


def add_reference_arguments(p, command: str) -> None:
    """The ``--make-reference`` options of a command that keeps a reference run: its commit, command, config,
    ``hjcp bench train`` rate and wall time."""
    p.add_argument("--make-reference", nargs=2, metavar=("RESULTS", "REFERENCE"),
                   help="copy a finished run's tables into a reference folder")
    p.add_argument("--commit", help="with --make-reference: the run's commit")
    p.add_argument("--command", default=command, help="with --make-reference: the command that ran")
    p.add_argument("--config", default="config.yaml", help="with --make-reference: the run's config file")
    p.add_argument("--rate", help="with --make-reference: `hjcp bench train`'s rate on the run's machine")
    p.add_argument("--wall", help="with --make-reference: how long the run took, as measured")


def reference_from_arguments(p, args, **kwargs) -> None:
    """``make_reference`` from the options of ``add_reference_arguments`` (``kwargs``: its tables and stages),
    printing each file it writes."""
    if not args.commit:
        p.error("--make-reference needs --commit")
    for path in make_reference(*args.make_reference, commit=args.commit, command=args.command,
                               config=yaml.safe_load(Path(args.config).read_text()), rate=args.rate, wall=args.wall,
                               **kwargs):
        print(path)


def main(argv=None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="python -m hjcp.report.findings", description=__doc__.split("\n\n")[0])
    p.add_argument("--readme", nargs=2, metavar=("README", "REFERENCE"),
                   help="regenerate README's results block from the reference folder")
    p.add_argument("--check", action="store_true", help="with --readme: exit 1 if the block is not as generated")
    add_reference_arguments(p, "make run")
    p.add_argument("results", nargs="?", help="a results folder: print its findings")
    args = p.parse_args(argv)
    try:
        if args.readme:
            readme, reference = args.readme
            return regenerate(readme, reference, lambda text: update_readme(text, reference), args.check,
                              f"python -m hjcp.report.findings --readme {readme} {reference}")
        elif args.make_reference:
            reference_from_arguments(p, args)
        elif args.results:
            print(findings_markdown(findings(args.results)))
        else:
            p.error("give a results folder, --readme or --make-reference")
    except (OSError, ValueError, KeyError, IndexError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
