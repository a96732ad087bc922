"""Every file under a run's results folder: one table of names, formatted and parsed from the same templates.

``Layout(root).member(3)`` is ``<root>/members/seed3.pt``, and ``parse`` reads
any such path back into its kind and fields. A field given as a string is
used as it is, so ``Layout(root).member("{seed}")`` is the Snakemake pattern
of the same file. The workflow's plan (``hjcp.pipeline.plan``), its rules and
the readers in ``hjcp.artifacts`` all name files through this table.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import PurePosixPath


def alpha_label(alpha: float) -> str:
    """The canonical text of an alpha in file names and tables: ``0.06``, ``0.1``."""
    return repr(float(alpha))


# kind -> the file's path under the results folder. Fields: seed, size, last, index (integers); alpha (a number
# as alpha_label writes it); ext (a file extension); subset, owner, controller, policy, name, stage (names).
TEMPLATES = {
    "member": "members/seed{seed}.pt",
    "training_log": "members/seed{seed}.train.csv",
    "calibration": "calibration/seed{seed}.csv",
    "joint_residuals": "calibration/ensemble{subset}_joint.csv",
    "fresh": "coverage/fresh/seed{seed}.csv",
    "quantile": "quantiles/seed{seed}/alpha{alpha}.json",
    "member_quantiles": "quantiles/seed{seed}.json",
    "owner_quantile": "quantiles/{owner}/alpha{alpha}.json",
    "nominal_cell": "eval/cells/nominal.csv",
    "cell": "eval/cells/{controller}/alpha{alpha}.csv",
    "deployed": "eval/deployed/{controller}/alpha{alpha}.csv",
    "selection": "eval/selection/{controller}/alpha{alpha}.csv",
    "eval_summary": "eval/summary.csv",
    "certificate": "certify/{controller}_alpha{alpha}.csv",
    "certify_summary": "certify/summary.csv",
    "coverage": "coverage/alpha{alpha}.csv",
    "coverage_summary": "coverage/summary.{ext}",
    "deployment_audit": "coverage/deployment/alpha{alpha}.csv",
    "deployment_summary": "coverage/deployment/summary.{ext}",
    "risk": "risk/{policy}.csv",
    "subset_job": "subsets/size{size}_last{last}.csv",
    "draw_job": "draws/job{index}.csv",
    "draws": "draws/draws.csv",
    "adaptive_trials": "adaptive/{shift}.csv",
    "primary_plan": "primary/plan.json",
    "primary_cell": "primary/cells/{controller}/alpha{alpha}.csv",
    "known_answer": "known_answer/summary.{ext}",
    "safe_sets": "known_answer/safe_sets.{ext}",
    "table": "tables/{name}.{ext}",
    "figure": "figures/{name}.{ext}",
    "page": "index.html",
    "findings": "findings.md",
    "comparison": "comparison.{ext}",
    "log": "logs/{stage}/{name}.log",
    "benchmark": "benchmarks/{stage}/{name}.tsv",
    "run_log": "logs/{name}.log",  # a job of its own stage (the results page, the known answer)
    "run_benchmark": "benchmarks/{name}.tsv",
}

# What each field may be, as a regular expression (a field not named here is any name without a slash); the
# controller names' grammar (hjcp.evaluate.names) and the workflow's wildcards use the same.
FIELD_PATTERNS = {"seed": r"\d+", "size": r"\d+", "last": r"\d+", "index": r"\d+",
                  "alpha": r"\d+(?:\.\d+)?(?:e-?\d+)?", "ext": r"[a-z]+", "subset": r"\d+(?:(?:-|\+)\d+)*"}
_INTEGER = {"seed", "size", "last", "index"}


def _regex(template: str) -> re.Pattern:
    parts, last = [], 0
    for found in re.finditer(r"\{(\w+)\}", template):
        parts.append(re.escape(template[last:found.start()]))
        name = found.group(1)
        parts.append(f"(?P<{name}>{FIELD_PATTERNS.get(name, r'[^/]+?')})")
        last = found.end()
    parts.append(re.escape(template[last:]))
    return re.compile("".join(parts))


_PATTERNS = {kind: _regex(template) for kind, template in TEMPLATES.items()}
_SUFFIXES = {kind: re.compile(r"(?:.*/)?(?:" + pattern.pattern + ")") for kind, pattern in _PATTERNS.items()}
# Where two templates match one path, the one first here wins: a member's own quantile directory is seed<S>,
# never an owner, and pi_nom's cell is no controller's alpha file.
_PARSE_ORDER = sorted(TEMPLATES, key=lambda kind: ("{" in TEMPLATES[kind], kind in ("owner_quantile", "log",
                                                                                  "benchmark", "run_log",
                                                                                  "run_benchmark")))


@dataclass(frozen=True)
class Parsed:
    """A results file read back: its kind (a key of ``TEMPLATES``) and its fields (integers, floats, names)."""

    kind: str
    fields: dict

    def __getattr__(self, name):
        if name == "fields":
            raise AttributeError(name)
        try:
            return self.fields[name]
        except KeyError:
            raise AttributeError(name) from None


def field_text(value) -> str:
    """A field as a path writes it: an alpha (a float) by ``alpha_label``; a string as it is (a label already, or
    a Snakemake wildcard such as ``"{alpha}"``); an integer in decimal."""
    if isinstance(value, float):
        return alpha_label(value)
    return str(value)


def parse_path(path: str | os.PathLike, root: str | None = None) -> Parsed:
    """The kind and fields of a results file from its path: relative to ``root`` if given, else from the
    path's end (so a copy of a run's files elsewhere reads the same). A path of no known kind is an error."""
    text = PurePosixPath(os.fspath(path)).as_posix()
    if root is not None:
        prefix = root.rstrip("/") + "/"
        if not text.startswith(prefix):
            raise ValueError(f"{path}: not under the results folder {root!r}")
        text = text[len(prefix):]
    for kind in _PARSE_ORDER:
        found = (_PATTERNS if root is not None else _SUFFIXES)[kind].fullmatch(text)
        if found:
            fields = {k: int(v) if k in _INTEGER else float(v) if k == "alpha" else v
                      for k, v in found.groupdict().items()}
            return Parsed(kind, fields)
    raise ValueError(f"{path}: not a results file of any known kind (hjcp.core.layout.TEMPLATES)")


def by_alpha(paths, field: str | None = None) -> dict:
    """A job's declared files by the alpha in their names, in the order given: alpha -> the files at it, or
    with ``field``, alpha -> that field (``controller``, ``owner``) -> the one file. The workflow declares each
    file once, as an input or output; a job reads which alpha (and whose) each file is from its name."""
    grouped: dict = {}
    for path in paths:
        found = parse_path(path)
        alpha = found.fields.get("alpha")
        if alpha is None:
            raise ValueError(f"{path}: a {found.kind} file names no alpha")
        if field is None:
            grouped.setdefault(alpha, []).append(path)
            continue
        at = grouped.setdefault(alpha, {})
        if found.fields[field] in at:
            raise ValueError(f"{path}: a second file of {found.fields[field]} at alpha {alpha:g}")
        at[found.fields[field]] = path
    return grouped


def one_by_alpha(paths) -> dict[float, str]:
    """alpha -> the one file at it (``by_alpha`` where each alpha has exactly one file)."""
    grouped = by_alpha(paths)
    twice = {alpha: files for alpha, files in grouped.items() if len(files) > 1}
    if twice:
        raise ValueError(f"one file per alpha expected, got {twice}")
    return {alpha: files[0] for alpha, files in grouped.items()}


def same_alphas(job: str, **by_alpha_maps) -> list[float]:
    """The alphas of mappings that must cover the same alphas, in the first one's order; a mapping that is None
    is not checked."""
    (first, firsts), *others = by_alpha_maps.items()
    alphas = [float(a) for a in firsts]
    for name, mapping in others:
        if mapping is not None and sorted(float(a) for a in mapping) != sorted(alphas):
            raise ValueError(f"{job}: {name} covers alphas {sorted(map(float, mapping))} but {first} "
                             f"covers {sorted(alphas)}")
    return alphas


class Layout:
    """The paths of one results folder, ``root``: one method per kind of file, each a ``TEMPLATES`` entry."""

    def __init__(self, root: str | os.PathLike = "results"):
        self.root = os.fspath(root).rstrip("/")

    def path(self, kind: str, **fields) -> str:
        return f"{self.root}/" + TEMPLATES[kind].format(**{k: field_text(v) for k, v in fields.items()})

    def parse(self, path: str | os.PathLike) -> Parsed:
        return parse_path(path, self.root)

    def member(self, seed):
        return self.path("member", seed=seed)

    def training_log(self, seed):
        return self.path("training_log", seed=seed)

    def calibration(self, seed):
        return self.path("calibration", seed=seed)

    def joint_residuals(self, subset: str):
        return self.path("joint_residuals", subset=subset)

    def fresh(self, seed):
        return self.path("fresh", seed=seed)

    def quantile(self, seed, alpha):
        return self.path("quantile", seed=seed, alpha=alpha)

    def member_quantiles(self, seed):
        return self.path("member_quantiles", seed=seed)

    def owner_quantile(self, owner: str, alpha):
        """The quantile file of a member or an ensemble in a mode other than the paper's (``member3_closed_loop``,
        ``ensemble1-5_joint``: ``hjcp.evaluate.names.ControllerSpec.quantile_owner``)."""
        return self.path("owner_quantile", owner=owner, alpha=alpha)

    def cell(self, controller: str, alpha=None):
        """An evaluation cell; pi_nom's (``nominal``) has no alpha."""
        if controller == "nominal":
            return self.path("nominal_cell")
        return self.path("cell", controller=controller, alpha=alpha)

    def deployed(self, controller: str, alpha):
        """A cell's coverage (b) states, which its evaluate job writes beside it."""
        return self.path("deployed", controller=controller, alpha=alpha)

    def selection(self, controller: str, alpha):
        return self.path("selection", controller=controller, alpha=alpha)

    def eval_summary(self):
        return self.path("eval_summary")

    def certificate(self, controller: str, alpha):
        return self.path("certificate", controller=controller, alpha=alpha)

    def certify_summary(self):
        return self.path("certify_summary")

    def coverage(self, alpha):
        return self.path("coverage", alpha=alpha)

    def coverage_summary(self, ext: str):
        return self.path("coverage_summary", ext=ext)

    def deployment_audit(self, alpha):
        return self.path("deployment_audit", alpha=alpha)

    def deployment_summary(self, ext: str):
        return self.path("deployment_summary", ext=ext)

    def risk(self, policy: str):
        return self.path("risk", policy=policy)

    def subset_job(self, size, last):
        return self.path("subset_job", size=size, last=last)

    def adaptive_trials(self, shift: str):
        return self.path("adaptive_trials", shift=shift)

    def draw_job(self, index):
        return self.path("draw_job", index=index)

    def draws(self):
        return self.path("draws")

    def primary_plan(self):
        return self.path("primary_plan")

    def primary_cell(self, controller, alpha):
        return self.path("primary_cell", controller=controller, alpha=alpha)

    def known_answer(self, ext: str):
        return self.path("known_answer", ext=ext)

    def safe_sets(self, ext: str):
        return self.path("safe_sets", ext=ext)

    def table(self, name: str, ext: str):
        return self.path("table", name=name, ext=ext)

    def figure(self, name: str, ext: str):
        return self.path("figure", name=name, ext=ext)

    def page(self):
        return self.path("page")

    def findings(self):
        return self.path("findings")

    def comparison(self, ext: str):
        """The run against the reference of ``reference:`` (``hjcp.report.compare``)."""
        return self.path("comparison", ext=ext)

    def log(self, stage: str | None, name: str):
        """A job's log, in its stage's folder (``logs/<stage>/<name>.log``), or with ``stage`` None at the top."""
        return self.path("log", stage=stage, name=name) if stage else self.path("run_log", name=name)

    def benchmark(self, stage: str | None, name: str):
        return self.path("benchmark", stage=stage, name=name) if stage else self.path("run_benchmark", name=name)
