"""The adaptive mode's table: per distribution, each member and the full ensemble in every mode on the same trials.

Per row: the trial rates with 95% Wilson intervals; the release states scored and the miscoverage of the deployed
bound at them; the threshold at the start and the end; and the paired differences in violation and success from
the paper's mode and from ``closed_loop_tested`` on the same trials (``hjcp.evaluate.subsets.paired_differences``:
95% intervals, and the non-inferiority p-value at the config's margins).

The miscoverage of a fixed mode comes with a 95% Wilson interval: its release states are one per trial, from
independent trials, at one threshold. That of ``adaptive`` does not (its threshold depends on the earlier
errors); it comes with the deterministic radius of ``hjcp.safety.adaptive`` for this run instead,
``(B - L + eta n_max) / (eta N)`` with ``B`` and ``L`` the largest and smallest of the start and the scores
observed. Adaptive's rate intervals and paired differences treat its trials as independent, as the fixed modes'
are; its threshold's dependence on earlier batches makes them approximate.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from hjcp.core.conformal import wilson_interval
from hjcp.evaluate.subsets import paired_differences
from hjcp.safety.adaptive import radii_at_batch_ends
from hjcp.safety.modes import MODES, PAPER_MODE

REFERENCES = {"paper": PAPER_MODE, "tested": "closed_loop_tested"}


def _rates(frame: pd.DataFrame) -> dict:
    n = len(frame)
    row = {"trials": n}
    for event, column in (("violation", "violated"), ("success", "success")):
        k = int(frame[column].sum())
        low, high = wilson_interval(k, n)
        row.update({f"{event}_rate": k / n, f"{event}_low": low, f"{event}_high": high})
    return row


def batch_end_radii(frame: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """One controller's adaptive sequence (rows of ``hjcp.evaluate.adaptive.COLUMNS``): ``radii_at_batch_ends``
    of its scored release states."""
    released = frame[frame.released.astype(bool)]
    return radii_at_batch_ends(float(frame.q.iloc[0]), float(frame.eta.iloc[0]), released.score.to_numpy(),
                               released.batch.to_numpy())


def _coverage(frame: pd.DataFrame, mode: str) -> dict:
    released = frame[frame.released.astype(bool)]
    n, e = len(released), int(released.error.sum())
    row = {"release_states": n, "errors": e, "miscoverage": e / n if n else np.nan,
           "q_start": float(frame.q.iloc[0]), "q_end": float(frame.q.iloc[-1])}
    if mode == "adaptive":
        radii = batch_end_radii(frame)[1]
        row.update({"miscoverage_low": np.nan, "miscoverage_high": np.nan,
                    "bound": float(radii[-1]) if radii.size else float("inf")})
    else:
        low, high = wilson_interval(e, n) if n else (np.nan, np.nan)
        row.update({"miscoverage_low": low, "miscoverage_high": high, "bound": np.nan})
    return row


def adaptive_table(trials: pd.DataFrame, margins: dict) -> pd.DataFrame:
    """One row per distribution, controller and mode of ``trials`` (``hjcp.evaluate.adaptive.COLUMNS``)."""
    rows = []
    order = {m: i for i, m in enumerate(MODES)}
    for (shift, controller), group in trials.groupby(["shift", "controller"], sort=False):
        by_mode = {m: g.sort_values("trial") for m, g in group.groupby("mode", sort=False)}
        for mode in sorted(by_mode, key=order.get):
            frame = by_mode[mode]
            row = {"shift": shift, "controller": controller, "mode": mode, **_rates(frame),
                   **_coverage(frame, mode)}
            for label, reference in REFERENCES.items():
                twin = by_mode.get(reference)
                columns = (paired_differences(frame, twin, margins)[1] if twin is not None and reference != mode
                           else {})
                for event in ("violation", "success"):
                    for part in ("difference", "difference_low", "difference_high", "p"):
                        row[f"{label}_{event}_{part}"] = columns.get(f"{event}_{part}", np.nan)
            rows.append(row)
    return pd.DataFrame(rows)


def _rate(r, key: str) -> str:
    return f"{r[f'{key}_rate']:.3f} [{r[f'{key}_low']:.3f}, {r[f'{key}_high']:.3f}]"


def _miss(r) -> str:
    if not r.release_states:
        return "no release state"
    if np.isfinite(r.bound):
        return f"{r.miscoverage:.3f} (radius {r.bound:.3f})"
    return f"{r.miscoverage:.3f} [{r.miscoverage_low:.3f}, {r.miscoverage_high:.3f}]"


def _difference(r, label: str, event: str) -> str:
    d = r[f"{label}_{event}_difference"]
    if not np.isfinite(d):
        return "-"
    return f"{d:+.3f} [{r[f'{label}_{event}_difference_low']:+.3f}, {r[f'{label}_{event}_difference_high']:+.3f}]"


def _q(v: float) -> str:
    return "-" if not np.isfinite(v) and not np.isinf(v) else ("inf" if np.isinf(v) else f"{v:.3f}")


def adaptive_markdown(t: pd.DataFrame, alpha: float, step: float, batch: int) -> str:
    lines = [
        f"# The adaptive mode beside the fixed modes (alpha = {alpha:g})", "",
        *[f"- {x}" for x in adaptive_sentences(t, alpha)], "",
        f"Each distribution is one sequence of {int(t.trials.iloc[0]):,} trials, the same for every row. "
        f"`adaptive` starts at the open-loop threshold, runs them in batches of {batch} and moves its threshold "
        f"after each batch by {step:g} times the scores' scale per release state, up for each error and down by "
        "alpha for each (`hjcp.safety.adaptive`); the fixed modes keep theirs. "
        "Miscoverage is the share of scored release states (one per trial in which pi_nom acted) where the "
        "deployed bound failed, V* < V - q: a fixed mode's with its 95% Wilson interval, adaptive's with its "
        "deterministic long-run radius for this run. Rates carry 95% Wilson intervals; differences are paired on "
        "the same trials (95% intervals), against the paper's mode and against `closed_loop_tested`; for "
        "`adaptive`, whose threshold depends on earlier batches, both treat its trials as independent and are "
        "approximate. The paper's mode promises each member's bound at alpha, and the ensemble's jointly only "
        "at M alpha. q: a member's "
        "threshold, the ensemble's multiplier of the joint scales (the paper's mode keeps per-member thresholds).",
        "",
    ]
    for shift, part in t.groupby("shift", sort=False):
        lines += [f"## Distribution: {shift}", "",
                  "| controller | mode | violation | success | miscoverage at release | q start -> end "
                  "| violation - paper | success - paper | violation - tested | success - tested |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for _, r in part.iterrows():
            lines.append(f"| {r.controller} | {r['mode']} | {_rate(r, 'violation')} | {_rate(r, 'success')} | "
                         f"{_miss(r)} | {_q(r.q_start)} -> {_q(r.q_end)} | "
                         f"{_difference(r, 'paper', 'violation')} | {_difference(r, 'paper', 'success')} | "
                         f"{_difference(r, 'tested', 'violation')} | {_difference(r, 'tested', 'success')} |")
        lines.append("")
    return "\n".join(lines)


def _interval_text(rate: float, low: float, high: float) -> str:
    return f"{rate:.3f} [{low:.3f}, {high:.3f}]"


def _against_alpha(r, alpha: float) -> str:
    """A fixed mode's miscoverage and where its 95% interval lies against alpha (an interval, no test)."""
    if not r.release_states:
        return "no release state"
    where = ("above" if r.miscoverage_low > alpha else "below" if r.miscoverage_high < alpha else "around")
    return f"{_interval_text(r.miscoverage, r.miscoverage_low, r.miscoverage_high)} (its interval {where} alpha)"


def _span(rows) -> str:
    """The smallest to the largest miscoverage of the rows that scored a release state."""
    found = [r.miscoverage for r in rows if r.release_states]
    if not found:
        return "none measured (no release state)"
    low, high = f"{min(found):.3f}", f"{max(found):.3f}"
    return low if low == high else f"{low} to {high}"


def _join(names) -> str:
    names = [n.removeprefix("member") for n in names]
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def adaptive_sentences(t: pd.DataFrame, alpha: float) -> list[str]:
    """The adaptive table's findings, one distribution at a time, each worded by what stands behind it: the
    long-run radius (a deterministic bound, which holds for the sequence the run met), Wilson intervals of the
    fixed modes (intervals, no test), and paired differences with their 95% intervals."""
    sentences = []
    for shift, part in t.groupby("shift", sort=False):
        rows = {(r.controller, r["mode"]): r for _, r in part.iterrows()}
        ensembles = [c for c in dict.fromkeys(part.controller) if c.startswith("ensemble")]
        members = [c for c in dict.fromkeys(part.controller) if not c.startswith("ensemble")]
        for name in ensembles:
            a = rows.get((name, "adaptive"))
            if a is None or not a.release_states:
                continue
            gap = abs(a.miscoverage - alpha)
            verdict = (f"holds: |miscoverage - alpha| = {gap:.3f} <= {a.bound:.3f}" if gap <= a.bound else
                       f"is exceeded, {gap:.3f} > {a.bound:.3f}: its conditions were not met")
            text = (f"{shift}, {name}: `adaptive` ends at miscoverage {a.miscoverage:.3f} at {a.release_states:,} "
                    f"release states (alpha {alpha:g}; the long-run bound, deterministic, with this run's radius, "
                    f"{verdict}; multiplier {a.q_start:.2f} -> {a.q_end:.2f})")
            fixed = [f"{mode} {_against_alpha(rows[(name, mode)], alpha)}" for mode in ("per_member", "joint",
                                                                                          "closed_loop_tested")
                     if (name, mode) in rows]
            sentences.append(text + "; the fixed modes on the same trials (95% Wilson intervals, no test; the "
                             "paper's mode promises alpha per member, M alpha jointly): " + ", ".join(fixed) + ".")
            sentences.append(f"{shift}, {name}, paired on {a.trials:,} trials, `adaptive` minus the paper's mode: "
                             f"violation {_difference(a, 'paper', 'violation')}, success "
                             f"{_difference(a, 'paper', 'success')}; minus `closed_loop_tested`: violation "
                             f"{_difference(a, 'tested', 'violation')}, success {_difference(a, 'tested', 'success')} "
                             "(95% intervals, approximate for `adaptive`, whose threshold depends on earlier "
                             "batches).")
        triples = [(m, rows.get((m, "adaptive")), rows.get((m, PAPER_MODE))) for m in members]
        triples = [(m, a, p) for m, a, p in triples if a is not None and p is not None]
        if triples:
            text = (f"{shift}, members {_join([m for m, _, _ in triples])}: miscoverage at release in `adaptive` "
                    f"{_span([a for _, a, _ in triples])}, in the paper's mode {_span([p for _, _, p in triples])}")
            fewer = [(m, a, p) for m, a, p in triples if a.release_states < 0.5 * p.release_states]
            if fewer:
                text += ("; fewer releases are fewer observations (a threshold that releases none stays where it "
                         "is): " +
                         ", ".join(f"{m} in `adaptive` released pi_nom in {a.release_states:,} of {a.trials:,} "
                                   f"trials, in the paper's mode in {p.release_states:,}, its q going "
                                   f"{a.q_start:.2f} -> {a.q_end:.2f}" for m, a, p in fewer))
            sentences.append(text + ".")
    return sentences


# -- the reference run of the target and docs/adaptive.md's results block -------------------------------------

TABLE = "tables/adaptive.csv"  # in a results folder and in the reference folder alike
BEGIN = ("<!-- results: generated from the reference run by `python -m hjcp.report.adaptive --doc docs/adaptive.md "
         "reference/adaptive`; edits here are overwritten -->")
END = "<!-- end of results -->"


def doc_block(reference) -> str:
    """The results block of ``docs/adaptive.md`` from a reference folder of the adaptive target: where the run
    comes from (its ``run.yaml``), the findings and the table, each generated from its ``tables/adaptive.csv``."""
    from pathlib import Path

    import yaml

    from hjcp.report.findings import RUN_FILE, run_header

    reference = Path(reference)
    run = yaml.safe_load((reference / RUN_FILE).read_text())
    config = run["config"]
    alpha, section = float(config["tables"]["alpha"]), config["adaptive"]
    head = run_header(run)
    seconds = (run.get("job_seconds") or {}).get("adaptive")
    if seconds:
        head += f"; its sequences {seconds:,.0f} job-seconds"
    head += f". Its table is kept in `{(reference / TABLE).as_posix()}`."
    t = pd.read_csv(reference / TABLE)
    body = adaptive_markdown(t, alpha, float(section["step"]), int(section["batch"]))
    body = body.split("\n", 2)[2]  # without its title: the page has its own
    return "\n".join([BEGIN, "", head, "", body.rstrip(), "", END])


def update_doc(text: str, reference) -> str:
    from hjcp.report.findings import replace_block

    return replace_block(text, lambda: doc_block(reference), BEGIN, END, "the page")


def main(argv=None) -> int:
    import argparse
    import sys

    from hjcp.report.findings import add_reference_arguments, reference_from_arguments, regenerate

    p = argparse.ArgumentParser(prog="python -m hjcp.report.adaptive",
                                description="the adaptive target's reference run and its page's results block")
    p.add_argument("--doc", nargs=2, metavar=("PAGE", "REFERENCE"), help="regenerate PAGE's results block")
    p.add_argument("--check", action="store_true", help="with --doc: exit 1 if the block is not as generated")
    add_reference_arguments(p, "snakemake -c2 adaptive")
    args = p.parse_args(argv)
    try:
        if args.doc:
            page, reference = args.doc
            return regenerate(page, reference, lambda text: update_doc(text, reference), args.check,
                              f"python -m hjcp.report.adaptive --doc {page} {reference}")
        elif args.make_reference:
            reference_from_arguments(p, args, tables={"adaptive": TABLE}, stages=("adaptive",))
        else:
            p.error("give --doc or --make-reference")
    except (OSError, ValueError, KeyError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
