"""Every file the workflow stages hand each other: its columns, its writer and its checked reader (no torch needed).

Every reader checks the schema and the invariants of what it reads, and a file
that fails them raises an ``ArtifactError`` naming the file, what is wrong and
the fix: delete it, or rerun the rule that wrote it.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pandas as pd

from hjcp.core.conformal import conformal_quantile, conformal_rank, coverage_distribution
from hjcp.core.files import atomic_write


class ArtifactError(ValueError):
    """A stage's output file that is missing, unreadable or breaks an invariant; the message names it."""


def artifact_error(path: str | os.PathLike, problem: str, rule: str) -> ArtifactError:
    return ArtifactError(f"{path}: {problem}. Delete it, or rerun with --forcerun {rule}")


def write_json(path: str | os.PathLike, record: dict) -> None:
    text = json.dumps(record, indent=2, sort_keys=True) + "\n"
    atomic_write(path, lambda tmp: Path(tmp).write_text(text))


def write_csv(path: str | os.PathLike, frame) -> None:
    atomic_write(path, lambda tmp: frame.to_csv(tmp, index=False, float_format="%.10g"))


def write_csv_markdown(stem: str | os.PathLike, frame, markdown: str) -> None:
    """``stem.csv`` (the frame) and ``stem.md`` (its Markdown view), each written atomically."""
    write_csv(f"{stem}.csv", frame)
    atomic_write(f"{stem}.md", lambda tmp: Path(tmp).write_text(markdown))


def read_table(path: str | os.PathLike, columns: Iterable[str], rule: str, **read_csv_args) -> pd.DataFrame:
    """A CSV file with at least ``columns``; any pandas or decoding error names the file."""
    path = Path(path)
    if not path.is_file():
        raise artifact_error(path, "no such file", rule)
    try:
        frame = pd.read_csv(path, **read_csv_args)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError, ValueError) as exc:
        raise artifact_error(path, f"not a readable CSV file ({type(exc).__name__}: {exc})".rstrip(), rule) from exc
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise artifact_error(path, f"lacks the columns {missing}", rule)
    return frame


def _finite(frame: pd.DataFrame, column: str, path, rule: str) -> np.ndarray:
    values = pd.to_numeric(frame[column], errors="coerce").to_numpy(dtype=float)
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        raise artifact_error(path, f"column {column!r} has {bad.size} missing or non-finite value(s), "
                                   f"first in data row {bad[0] + 1}", rule)
    return values


def _exact_indices(frame: pd.DataFrame, column: str, n: int, path, rule: str) -> None:
    values = pd.to_numeric(frame[column], errors="coerce")
    if values.isna().any() or sorted(values.astype(np.int64)) != list(range(n)):
        raise artifact_error(path, f"column {column!r} must hold 0..{n - 1}, each once", rule)


# -- calibration (rule calibrate) --------------------------------------------------------------

CALIBRATION_COLUMNS = ("trajectory", "t", "v_theta", "v_star", "score")


def read_calibration(path: str | os.PathLike, n_cal: int | None = None, rule: str = "calibrate") -> pd.DataFrame:
    """A calibration table: one row per trajectory, finite values, scores ``>= 0``, ``n_cal`` rows if given."""
    frame = read_table(path, CALIBRATION_COLUMNS, rule)
    n = len(frame)
    if n == 0:
        raise artifact_error(path, "holds no calibration rows", rule)
    if n_cal is not None and n != n_cal:
        raise artifact_error(path, f"holds {n} calibration rows, the config asks for n_cal = {n_cal}", rule)
    _exact_indices(frame, "trajectory", n, path, rule)
    for column in ("v_theta", "v_star"):
        _finite(frame, column, path, rule)
    scores = _finite(frame, "score", path, rule)
    negative = np.flatnonzero(scores < 0)
    if negative.size:
        raise artifact_error(path, f"{negative.size} negative score(s) (first {scores[negative[0]]:g} in data row "
                                   f"{negative[0] + 1}); a score max(0, V - V*) is >= 0", rule)
    return frame


def read_scores(path: str | os.PathLike, n_cal: int | None = None, rule: str = "calibrate") -> np.ndarray:
    """The checked nonconformity scores of a calibration table (written by ``rule``)."""
    return read_calibration(path, n_cal, rule).score.to_numpy(dtype=float)


# -- quantiles (rule quantile) -----------------------------------------------------------------

def read_quantile(path: str | os.PathLike, alpha: float | None = None) -> float:
    """q_hat from a per-alpha quantile file: a number ``>= 0`` or ``"inf"``; ``alpha``, if given, must match."""
    path = Path(path)
    if not path.is_file():
        raise artifact_error(path, "no such quantile file", "quantile")
    try:
        record = json.loads(path.read_text())
        raw = record["q_hat"]
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError) as exc:
        raise artifact_error(path, f"not a quantile file ({type(exc).__name__}: {exc})", "quantile") from exc
    q = _q_hat(raw, path, "quantile")
    if alpha is not None and record.get("alpha") != float(alpha):
        raise artifact_error(path, f"is the quantile at alpha = {record.get('alpha')!r}, expected {float(alpha)!r}",
                             "quantile")
    return q


def _q_hat(raw, path, rule: str, what: str = "q_hat") -> float:
    if raw == "inf":
        q = math.inf
    elif isinstance(raw, (int, float)) and not isinstance(raw, bool):
        q = float(raw)
    else:
        raise artifact_error(path, f"{what} must be a number or \"inf\", got {raw!r}", rule)
    if math.isnan(q) or q < 0:
        raise artifact_error(path, f"{what} = {q!r} is impossible: a quantile of scores >= 0 is >= 0 or +inf", rule)
    return q


def q_hat_json(q: float) -> float | str:
    """q_hat as a quantile file stores it: ``"inf"`` where no finite quantile exists."""
    return "inf" if math.isinf(q) else float(q)


def read_ensemble_quantiles(path: str | os.PathLike, alpha: float, seeds: Iterable[int], mode: str) -> dict[int, float]:
    """One ensemble's quantiles in one calibration mode at ``alpha`` (its own file for that alpha):
    seed -> q_hat, for exactly ``seeds``."""
    rule = "ensemble_quantiles"
    path = Path(path)
    if not path.is_file():
        raise artifact_error(path, "no such ensemble quantile file", rule)
    try:
        record = json.loads(path.read_text())
        stored_seeds, stored_mode, stored_alpha, entry = record["seeds"], record["mode"], record["alpha"], record["q_hat"]
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError) as exc:
        raise artifact_error(path, f"not an ensemble quantile file ({type(exc).__name__}: {exc})", rule) from exc
    seeds = sorted(int(s) for s in seeds)
    if stored_mode != mode or sorted(stored_seeds) != seeds:
        raise artifact_error(path, f"holds mode {stored_mode!r} for seeds {stored_seeds}, expected {mode!r} for "
                                   f"{seeds}", rule)
    if stored_alpha != float(alpha):
        raise artifact_error(path, f"holds the quantiles at alpha = {stored_alpha!r}, expected {float(alpha)!r}", rule)
    if not isinstance(entry, dict) or sorted(entry) != sorted(str(s) for s in seeds):
        raise artifact_error(path, f"q_hat must give one quantile per seed {seeds}", rule)
    return {s: _q_hat(entry[str(s)], path, rule, f"q_hat of seed {s}") for s in seeds}


# -- evaluation cells (rules evaluate and evaluate_nominal) -------------------------------------

CELL_COLUMNS = ("controller", "kind", "members", "strategy", "alpha", "trial", "violated", "success", "timed_out",
                "steps", "margin_min", "safe_steps", "safe_fraction", "switches")
OUTCOMES = ("violated", "success", "timed_out")


# The rule that writes each kind of cell (a kind of hjcp.core.layout), which a bad cell's error names.
CELL_RULES = {"cell": "evaluate", "nominal_cell": "evaluate_nominal", "selection": "evaluate_selection",
              "primary_cell": "evaluate_primary"}


def cell_identity(path: str | os.PathLike) -> tuple[str, float | None]:
    """``.../cells/member3/alpha0.06.csv`` -> ``("member3", 0.06)``; ``.../cells/nominal.csv`` -> ``("nominal", None)``
    (a selection cell likewise): what the results layout (``hjcp.core.layout``) says a cell's path holds."""
    from hjcp.core.layout import parse_path

    found = parse_path(path)
    if found.kind not in CELL_RULES:
        raise ValueError(f"{path}: not an evaluation cell path (eval/cells/<controller>/alpha<A>.csv, "
                         "eval/cells/nominal.csv, eval/selection/<controller>/alpha<A>.csv or "
                         "primary/cells/<controller>/alpha<A>.csv)")
    if found.kind == "nominal_cell":
        return "nominal", None
    return found.fields["controller"], found.fields["alpha"]


def read_cell(path: str | os.PathLike, trials: int | None = None) -> pd.DataFrame:
    """One evaluation cell: exactly ``trials`` trials, each once, one outcome each, and the path's controller and alpha."""
    from hjcp.core.layout import parse_path

    controller, alpha = cell_identity(path)
    rule = CELL_RULES[parse_path(path).kind]
    frame = read_table(path, CELL_COLUMNS, rule, keep_default_na=False, na_values=[""])
    n = len(frame)
    if n == 0 or (trials is not None and n != trials):
        raise artifact_error(path, f"holds {n} trials, the config asks for {trials}", rule)
    _exact_indices(frame, "trial", n, path, rule)
    for column in OUTCOMES:
        if frame[column].dtype != bool:
            raise artifact_error(path, f"column {column!r} must be True/False in every row", rule)
    per_trial = frame[list(OUTCOMES)].sum(axis=1)
    if (per_trial != 1).any():
        raise artifact_error(path, f"{int((per_trial != 1).sum())} trial(s) are not exactly one of "
                                   "violated, success or timed out", rule)
    if set(frame.controller) != {controller}:
        raise artifact_error(path, f"holds controllers {sorted(map(str, set(frame.controller)))}, its path names "
                                   f"{controller!r}", rule)
    alphas = pd.to_numeric(frame.alpha, errors="coerce")
    if alpha is None and alphas.notna().any() or alpha is not None and not (alphas == alpha).all():
        raise artifact_error(path, f"its alpha column does not match the alpha {alpha!r} of its path", rule)
    for column in ("steps", "margin_min", "safe_steps", "switches"):
        _finite(frame, column, path, rule)
    fraction = _finite(frame, "safe_fraction", path, rule)
    if ((fraction < 0) | (fraction > 1)).any():
        raise artifact_error(path, "column 'safe_fraction' leaves [0, 1]", rule)
    return frame


def read_cells(paths: Iterable[str | os.PathLike], trials: int | None = None) -> pd.DataFrame:
    return pd.concat([read_cell(p, trials) for p in paths], ignore_index=True)


# -- summaries and certificates ----------------------------------------------------------------

def read_summary(path: str | os.PathLike, controllers: Iterable[str] | None = None,
                 trials: int | None = None) -> pd.DataFrame:
    """``eval/summary.csv``: counts that add up, and exactly the expected ``controllers`` if given."""
    columns = ("controller", "alpha", "trials", "violations", "successes", "timeouts")
    frame = read_table(path, columns, "eval_summary", keep_default_na=False, na_values=[""])
    counts = frame[["violations", "successes", "timeouts"]].sum(axis=1)
    if (counts != frame.trials).any():
        raise artifact_error(path, "violations + successes + timeouts differ from trials", "eval_summary")
    if trials is not None and (frame.trials != trials).any():
        raise artifact_error(path, f"has cells whose trial count is not {trials}", "eval_summary")
    if controllers is not None:
        expected, found = set(controllers), set(frame.controller)
        if found != expected:
            raise artifact_error(path, f"controllers differ from the config's: missing {sorted(expected - found)}, "
                                       f"unexpected {sorted(found - expected)}", "eval_summary")
    return frame


CERTIFICATE_COLUMNS = ("policy", "alpha", "n_cert", "k", "beta_a", "beta_b", "mean", "delta", "lower_bound")


def read_certificate(path: str | os.PathLike, n_cert: Iterable[int] | None = None) -> pd.DataFrame:
    """A certification file: ``0 <= k <= n_cert``, ``Beta(n - k, k + 1)``, and the configured N_cert values."""
    frame = read_table(path, CERTIFICATE_COLUMNS, "certify")
    for column in ("n_cert", "k", "beta_a", "beta_b", "mean", "lower_bound"):
        _finite(frame, column, path, "certify")
    if not ((frame.k >= 0) & (frame.k <= frame.n_cert)).all():
        raise artifact_error(path, "a row has k outside [0, n_cert]", "certify")
    if not ((frame.beta_a == frame.n_cert - frame.k) & (frame.beta_b == frame.k + 1)).all():
        raise artifact_error(path, "a row's Beta parameters are not (n_cert - k, k + 1)", "certify")
    if n_cert is not None and sorted(frame.n_cert) != sorted(int(n) for n in n_cert):
        raise artifact_error(path, f"holds N_cert {sorted(frame.n_cert)}, the config asks for "
                                   f"{sorted(int(n) for n in n_cert)}", "certify")
    return frame


def read_joint_residuals(path: str | os.PathLike, seeds: Iterable[int]) -> dict[str, np.ndarray]:
    """A ``joint_residuals`` file's two splits, ``calibration`` and ``fresh``: residuals, one column per seed."""
    frame = read_table(path, ["split", *(f"r{s}" for s in seeds)], "joint_residuals")
    columns = [f"r{s}" for s in seeds]
    parts = {split: frame.loc[frame.split == split, columns].to_numpy(dtype=float) for split in ("calibration", "fresh")}
    for split, values in parts.items():
        if values.shape[0] == 0 or not np.isfinite(values).all():
            raise artifact_error(path, f"its {split} rows are missing or not finite", "joint_residuals")
    return parts


# -- quantile records (the quantile JSON files) --------------------------------------------------

def quantile_record(scores, alpha, seed: int) -> dict:
    """q_hat(alpha) of one member with the rank behind it; ``q_hat`` is ``"inf"`` when the rank exceeds n."""
    n = len(scores)
    q = conformal_quantile(scores, alpha)
    return {"seed": int(seed), "alpha": float(alpha), "n_cal": n, "rank": conformal_rank(n, alpha),
            "q_hat": q if math.isfinite(q) else "inf"}


def quantile_entry(record: dict) -> dict:
    """A ``quantile_record`` summarised with Lemma 1's Beta law of the coverage given the calibration set
    (``coverage_beta``, its parameters, and ``coverage_mean``); an infinite q_hat covers everything."""
    entry = {"q_hat": record["q_hat"], "rank": record["rank"]}
    try:
        law = coverage_distribution(record["n_cal"], record["alpha"])
    except ValueError:
        return {**entry, "coverage_beta": None, "coverage_mean": 1.0}
    return {**entry, "coverage_beta": [int(law.args[0]), int(law.args[1])], "coverage_mean": float(law.mean())}
