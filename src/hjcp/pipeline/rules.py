"""Each workflow rule's outputs and inputs, one registry entry per rule, and which rule writes a given file.

``RULES[name]`` holds two functions of a ``hjcp.pipeline.plan.Plan`` and the rule's wildcards: ``outputs``
(named paths, or lists of paths, as the rule declares them; a wildcard given as ``"{name}"`` stays a pattern)
and ``inputs`` (named lists of paths, for Snakemake's ``unpack``). ``producer`` maps a path back to the rule and
wildcards that write it, through the results layout (``hjcp.core.layout``). A new rule is one entry here, its
rule in ``workflow/rules`` and its job in ``hjcp.pipeline``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from hjcp.core.layout import FIELD_PATTERNS, field_text
from hjcp.evaluate.names import (CONTROLLER_PATTERN, SUBSET_PATTERN, controller_pattern, ensemble_name, member_name,
                                 owner_name,
                                 parse_controller, parse_owner, parse_subset, subset_label)
from hjcp.report import figures as figure_registry
from hjcp.safety.modes import MODES, PAPER_MODE, rollout_modes, score_modes

FIGURE_EXTS = ("pdf", "png")
SUMMARY_EXTS = ("csv", "md")
TABLE_EXTS = ("csv", "md", "tex")
PAGE_TEMPLATE = "src/hjcp/templates/results.html.j2"  # an input of the page: not code, so no digest sees it


@dataclass(frozen=True)
class Rule:
    outputs: Callable
    inputs: Callable


def _figure(plan, name):
    return [plan.layout.figure(name, e) for e in FIGURE_EXTS]


def member_figure(seed, kind: str) -> str:
    """A member's figure (``kind``: training or scores), named after its controller: ``member3_training``."""
    return f"{member_name(seed)}_{kind}"


def _member_inputs(plan, seeds):
    return [plan.layout.member(s) for s in seeds]


def _calibrations(plan, seeds):
    return [plan.layout.calibration(s) for s in seeds]


def _policy_inputs(plan, controller, alpha):
    """Members and quantiles that a controller at one alpha reads."""
    return {"members": plan.member_files(controller), "quantiles": plan.quantile_files(controller, alpha)}


def _audit_inputs(plan, policies, modes, every_alpha: bool = False):
    """A coverage audit's inputs: the members' files, calibrations and fresh states, the full ensemble's joint
    residuals, the (b) states of every audited policy at each alpha that `all` evaluates it at (every alpha,
    for the deployment target's audit), and the quantile files of the modes calibrated by rollouts."""
    L, seeds = plan.layout, plan.seeds
    rollout = plan.alphas if every_alpha else plan.rollout_alphas
    return {"members": _member_inputs(plan, seeds), "calibrations": _calibrations(plan, seeds),
            "fresh": [L.fresh(s) for s in seeds], "joint": [L.joint_residuals(plan.full)],
            "deployed": [L.deployed(c, a) for a in plan.alphas for c in policies
                         if every_alpha or a in plan.alphas_of(c)],
            "stored": [L.owner_quantile(o, a) for a in rollout for o in plan.rollout_owners(modes)]}


def _closed_loop_inputs(plan, owner):
    """A closed-loop calibration's inputs: a member's file and calibration set (its q_0), or an ensemble's
    members and joint residuals (its scales and q_0)."""
    seeds = plan.rollout_seeds(owner)
    if len(seeds) == 1 and owner == owner_name("member", seeds):
        return {"members": _member_inputs(plan, seeds), "calibrations": _calibrations(plan, seeds), "joint": []}
    return {"members": _member_inputs(plan, seeds), "calibrations": [],
            "joint": [plan.layout.joint_residuals(subset_label(seeds))]}


def _table1_cells(plan):
    controllers = plan.member_controllers + plan.member_mode_controllers + plan.full_ensembles
    return [plan.layout.cell(c, plan.table_alpha) for c in controllers] + [plan.layout.cell("nominal")]


def _table1_inputs(plan):
    """Table 1's cells, the members' quantile files in the paper's mode, and in each other mode that calibrates
    one member."""
    return {"cells": _table1_cells(plan), "quantiles": [plan.layout.quantile(s, plan.table_alpha) for s in plan.seeds],
            "mode_quantiles": [q for c in plan.member_mode_controllers for q in plan.quantile_files(c, plan.table_alpha)]}


def _table2_cells(plan):
    cells = []
    for subset in plan.subsets:
        seeds = parse_subset(subset)
        cells += [plan.layout.cell(member_name(s), plan.table_alpha) for s in seeds]
        cells += [plan.layout.cell(ensemble_name(seeds, st), plan.table_alpha) for st in plan.table_strategies]
    return sorted(set(cells))


def _selection_cells(plan, seeds):
    return [plan.layout.selection(member_name(s), plan.table_alpha) for s in seeds]


def _member_cells(plan, seeds):
    return [plan.layout.cell(member_name(s), plan.table_alpha) for s in seeds]


def _known_answer_inputs(plan):
    L, seeds, alpha = plan.layout, plan.seeds, plan.table_alpha
    return {"members": _member_inputs(plan, seeds), "quantiles": [L.quantile(s, alpha) for s in seeds],
            "cells": _member_cells(plan, seeds), "nominal": [L.cell("nominal")]}


def _scene_inputs(plan):
    return {"members": _member_inputs(plan, plan.seeds),
            "quantiles": [plan.layout.quantile(s, plan.table_alpha) for s in plan.seeds]}


def _risk_inputs(plan):
    """Every file that Learn then Test reads for the risk policies, once each: their members, and at each alpha
    that `all` evaluates a policy at, its quantile files and its evaluation cells."""
    files = {"members": [], "quantiles": [], "cells": []}
    for policy in plan.risk_policies:
        alphas = plan.alphas_of(policy)
        found = {"members": plan.member_files(policy),
                 "cells": [plan.layout.cell(policy, a) for a in alphas],
                 "quantiles": [q for a in alphas for q in plan.quantile_files(policy, a)]}
        for key, paths in found.items():
            files[key] += [p for p in paths if p not in files[key]]
    return files


def _deployment_summary(plan):
    return [plan.layout.deployment_summary(e) for e in SUMMARY_EXTS]


def _deployment_table(plan):
    return [plan.layout.table("deployment", e) for e in SUMMARY_EXTS]


def _evaluate_outputs(plan, controller, alphas):
    return {"cells": [plan.layout.cell(controller, a) for a in alphas],
            "deployed": [plan.layout.deployed(controller, a) for a in alphas]}


def _evaluate_inputs(plan, controller, alphas):
    return {"members": plan.member_files(controller),
            "quantiles": [q for a in alphas for q in plan.quantile_files(controller, a)]}


def _closed_loop_outputs(plan, owner, mode, alphas):
    return {"quantiles": [plan.layout.owner_quantile(f"{owner}_{mode}", a) for a in alphas]}


def _deployment_cells(plan):
    """The deployment table's cells at tables.alpha: every policy of the coverage audit and of the deployment
    target's, once each."""
    return [plan.layout.cell(c, plan.table_alpha) for c in dict.fromkeys(plan.coverage_policies + plan.deploy_policies)]


def _adaptive_inputs(plan):
    """The adaptive sequences' inputs: every member, its calibration table (the scale of its scores) and its
    quantile file at tables.alpha in the paper's mode, the
    closed_loop_tested files of each member and the full ensemble there, and the full ensemble's joint residuals
    (its scales and its start)."""
    L, seeds, alpha = plan.layout, plan.seeds, plan.table_alpha
    return {"members": _member_inputs(plan, seeds), "calibrations": _calibrations(plan, seeds),
            "quantiles": [L.quantile(s, alpha) for s in seeds],
            "tested": [L.owner_quantile(o, alpha) for o in plan.adaptive_tested],
            "joint": [L.joint_residuals(plan.full)] if len(seeds) > 1 else []}


def _adaptive_table_outputs(plan):
    return {"table": [plan.layout.table("adaptive", e) for e in SUMMARY_EXTS], "figure": _figure(plan, "adaptive")}


def _draws_table_outputs(plan):
    L = plan.layout
    return {"draws": L.draws(), "table": [L.table("draws", e) for e in SUMMARY_EXTS], "figure": _figure(plan, "draws")}


RULES = {
    "train": Rule(
        lambda p, seed: {"member": p.layout.member(seed), "curve": p.layout.training_log(seed)},
        lambda p, seed: {}),
    "calibrate": Rule(
        lambda p, seed: {"calibration": p.layout.calibration(seed), "fresh": p.layout.fresh(seed)},
        lambda p, seed: {"member": [p.layout.member(seed)]}),
    "quantile": Rule(
        lambda p, seed, alpha: {"quantile": p.layout.quantile(seed, alpha)},
        lambda p, seed, alpha: {"calibration": [p.layout.calibration(seed)]}),
    "quantiles": Rule(
        lambda p, seed: {"quantiles": p.layout.member_quantiles(seed)},
        lambda p, seed: {"quantiles": [p.layout.quantile(seed, a) for a in p.alphas]}),
    "ensemble_quantiles": Rule(
        lambda p, subset, mode, alpha: {"quantile": p.layout.owner_quantile(owner_name("ensemble", subset, mode),
                                                                            alpha)},
        lambda p, subset, mode, alpha: {
            "calibrations": _calibrations(p, parse_subset(subset)),
            "joint": [p.layout.joint_residuals(subset)] if MODES[mode].needs_joint else []}),
    # A mode calibrated by rollouts at the alphas that `all` runs it at (Plan.rollout_alphas), and at the rest of
    # the grid (Plan.grid_alphas, the deployment target's); each alpha's streams are its own, so the split
    # changes no file.
    "closed_loop_quantiles": Rule(
        lambda p, owner, mode: _closed_loop_outputs(p, owner, mode, p.rollout_alphas),
        lambda p, owner, mode: _closed_loop_inputs(p, owner)),
    "closed_loop_quantiles_grid": Rule(
        lambda p, owner, mode: _closed_loop_outputs(p, owner, mode, p.grid_alphas),
        lambda p, owner, mode: _closed_loop_inputs(p, owner)),
    "evaluate_nominal": Rule(lambda p: {"cell": p.layout.cell("nominal")}, lambda p: {}),
    "evaluate": Rule(
        lambda p, controller: _evaluate_outputs(p, controller, p.alphas),
        lambda p, controller: _evaluate_inputs(p, controller, p.alphas)),
    # A controller in a mode calibrated by rollouts, likewise in two parts.
    "evaluate_rollout": Rule(
        lambda p, controller: _evaluate_outputs(p, controller, p.rollout_alphas),
        lambda p, controller: _evaluate_inputs(p, controller, p.rollout_alphas)),
    "evaluate_rollout_grid": Rule(
        lambda p, controller: _evaluate_outputs(p, controller, p.grid_alphas),
        lambda p, controller: _evaluate_inputs(p, controller, p.grid_alphas)),
    "evaluate_selection": Rule(
        lambda p, controller, alpha: {"cell": p.layout.selection(controller, alpha)},
        lambda p, controller, alpha: _policy_inputs(p, controller, alpha)),
    "eval_summary": Rule(
        lambda p: {"summary": p.layout.eval_summary()},
        lambda p: {"cells": p.evaluation_cells()}),
    "certify": Rule(
        lambda p, controller, alpha: {"certificate": p.layout.certificate(controller, alpha)},
        lambda p, controller, alpha: _policy_inputs(p, controller, alpha)),
    "certify_summary": Rule(
        lambda p: {"summary": p.layout.certify_summary()},
        lambda p: {"certificates": [p.layout.certificate(c, p.cert_alpha) for c in p.cert_policies]}),
    "table1": Rule(
        lambda p: {"table": [p.layout.table("table1", e) for e in TABLE_EXTS]},
        _table1_inputs),
    "table2": Rule(
        lambda p: {"table": [p.layout.table("table2", e) for e in TABLE_EXTS]},
        lambda p: {"cells": _table2_cells(p),
                   "selection": _selection_cells(p, sorted({s for sub in p.subsets for s in parse_subset(sub)}))}),
    "cell_figure": Rule(
        lambda p, figure: {"figure": _figure(p, figure)},
        lambda p, figure: {"cells": [p.layout.cell(c, a) for c in p.cell_figures()[figure]["read"]
                                     for a in p.alphas_of(c)]}),
    "fig3b_certificate": Rule(
        lambda p: {"figure": _figure(p, "fig3b_certificate")},
        lambda p: {"certificate": [p.layout.certificate(p.ensemble_main, p.cert_alpha)]}),
    "fig4_env": Rule(lambda p: {"figure": _figure(p, "fig4_env")}, _scene_inputs),
    "value_slice": Rule(lambda p: {"figure": _figure(p, "value_slice")}, _scene_inputs),
    "member_figures": Rule(
        lambda p, seed: {"training": _figure(p, member_figure(seed, "training")),
                         "scores": _figure(p, member_figure(seed, "scores"))},
        lambda p, seed: {"member": [p.layout.member(seed)], "history": [p.layout.training_log(seed)],
                         "calibration": [p.layout.calibration(seed)],
                         "quantiles": [p.layout.member_quantiles(seed)]}),
    "known_answer": Rule(
        lambda p: {"summary": [p.layout.known_answer(e) for e in SUMMARY_EXTS],
                   "figure": [p.layout.safe_sets(e) for e in FIGURE_EXTS]},
        _known_answer_inputs),
    "joint_residuals": Rule(
        lambda p, subset: {"residuals": p.layout.joint_residuals(subset)},
        lambda p, subset: {"members": _member_inputs(p, parse_subset(subset))}),
    "coverage_audit": Rule(
        lambda p: {"audits": [p.layout.coverage(a) for a in p.alphas]},
        lambda p: _audit_inputs(p, p.coverage_policies, p.eval_modes)),
    "coverage_summary": Rule(
        lambda p: {"summary": [p.layout.coverage_summary(e) for e in SUMMARY_EXTS]},
        lambda p: {"audits": [p.layout.coverage(a) for a in p.alphas]}),
    "coverage_validity": Rule(
        lambda p: {"figure": _figure(p, "coverage_validity")},
        lambda p: {"summary": [p.layout.coverage_summary("csv")]}),
    "risk": Rule(
        lambda p: {"risks": [p.layout.risk(c) for c in p.risk_policies]},
        _risk_inputs),
    "risk_table": Rule(
        lambda p: {"table": [p.layout.table("risk", e) for e in SUMMARY_EXTS]},
        lambda p: {"risks": [p.layout.risk(c) for c in p.risk_policies]}),
    "subset_cells": Rule(
        lambda p, size, last: {"cells": p.layout.subset_job(size, last)},
        lambda p, size, last: {"members": _member_inputs(p, p.subset_job_seeds(last)),
                               "calibrations": _calibrations(p, p.subset_job_seeds(last)),
                               "joint": p.subset_job_joints(size, last),
                               "cells": p.subset_job_cells(size, last)}),
    "subsets_table": Rule(
        lambda p: {"table": [p.layout.table("subsets", e) for e in SUMMARY_EXTS], "figure": _figure(p, "subsets")},
        lambda p: {"cells": [p.layout.subset_job(n, last) for n, last in p.subset_jobs],
                   "members": _member_cells(p, p.seeds), "selection": _selection_cells(p, p.seeds)}),
    "deployment_audit": Rule(
        lambda p: {"audits": [p.layout.deployment_audit(a) for a in p.alphas]},
        lambda p: _audit_inputs(p, p.deploy_policies, p.deploy_modes, every_alpha=True)),
    "deployment_summary": Rule(
        lambda p: {"summary": _deployment_summary(p)},
        lambda p: {"audits": [p.layout.deployment_audit(a) for a in p.alphas]}),
    "deployment_table": Rule(
        lambda p: {"table": _deployment_table(p)},
        lambda p: {"cells": _deployment_cells(p),
                   "coverage": [p.layout.coverage_summary("csv")]
                   + ([p.layout.deployment_summary("csv")] if p.deploy_modes else [])}),
    # Without a mode of its own (deploy_modes empty) the target is the deployment table of `all`'s modes alone.
    "deployment": Rule(None, lambda p: {"outputs": _deployment_table(p) + (_deployment_summary(p) if p.deploy_modes
                                                                          else [])}),
    "draw_cells": Rule(
        lambda p, index: {"cells": p.layout.draw_job(index)},
        lambda p, index: {"members": _member_inputs(p, p.draw_job_seeds(index)),
                          "calibrations": _calibrations(p, p.draw_job_seeds(index))}),
    "draws_table": Rule(
        _draws_table_outputs,
        lambda p: {"cells": [p.layout.draw_job(i) for i in range(len(p.draw_jobs))],
                   "members": _member_cells(p, p.draw_pool), "selection": _selection_cells(p, p.draw_pool)}),
    "draws": Rule(None, lambda p: {"outputs": [p.layout.draws(), *_draws_table_outputs(p)["table"],
                                               *_draws_table_outputs(p)["figure"]]}),
    "adaptive_run": Rule(
        lambda p, shift: {"trials": p.layout.adaptive_trials(shift)},
        lambda p, shift: _adaptive_inputs(p)),
    "adaptive_table": Rule(
        _adaptive_table_outputs,
        lambda p: {"trials": [p.layout.adaptive_trials(s) for s in p.adaptive_shifts]}),
    "adaptive": Rule(None, lambda p: {"outputs": [f for files in _adaptive_table_outputs(p).values() for f in files]}),
    "primary_plan": Rule(
        lambda p: {"plan": p.layout.primary_plan()},
        lambda p: {"cells": [p.layout.cell(c, p.table_alpha) for c in p.primary_controllers],
                   "selection": _selection_cells(p, p.seeds)}),
    "evaluate_primary": Rule(
        lambda p, controller: {"cell": p.layout.primary_cell(controller, p.table_alpha)},
        lambda p, controller: {**_policy_inputs(p, controller, p.table_alpha), "plan": [p.layout.primary_plan()]}),
    "primary_table": Rule(
        lambda p: {"table": [p.layout.table("primary", e) for e in SUMMARY_EXTS]},
        lambda p: {"cells": [p.layout.primary_cell(c, p.table_alpha) for c in p.primary_controllers],
                   "plan": [p.layout.primary_plan()]}),
    "findings": Rule(
        lambda p: {"findings": p.layout.findings()},
        lambda p: {"tables": p.findings_inputs()}),
    "compare_reference": Rule(
        lambda p: {"comparison": [p.layout.comparison(e) for e in SUMMARY_EXTS]},
        lambda p: p.reference_tables()),
    "results_page": Rule(
        lambda p: {"page": p.layout.page()},
        lambda p: {"reports": p.page_reports(), "markdown": p.page_markdown(), "tables": p.page_tables(),
                   "figures": p.page_figures(), "template": [PAGE_TEMPLATE]}),
    "all": Rule(None, lambda p: {"outputs": p.all_outputs() + [p.layout.page()]}),
}
TARGETS = tuple(name for name, rule in RULES.items() if rule.outputs is None)  # rules that only gather others

# What each wildcard may match: the workflow's (seed, alpha, controller), and those of the rules that have more.
SHIFT_PATTERN = r"[a-z][a-z0-9_]*"  # a distribution of the adaptive target (hjcp.pipeline.config_checks)
WILDCARD_PATTERNS = {"seed": FIELD_PATTERNS["seed"], "alpha": FIELD_PATTERNS["alpha"], "controller": CONTROLLER_PATTERN}


def rule_patterns(rule: str) -> dict[str, str]:
    """The wildcard constraints of one rule beyond ``WILDCARD_PATTERNS``."""
    score = "|".join(m for m in score_modes(MODES) if m != PAPER_MODE) or "(?!)"
    rollout = "|".join(rollout_modes(MODES)) or "(?!)"
    owner = {"owner": rf"member\d+|ensemble{SUBSET_PATTERN}", "mode": rollout}
    return {"ensemble_quantiles": {"subset": SUBSET_PATTERN, "mode": score},
            "closed_loop_quantiles": owner, "closed_loop_quantiles_grid": owner,
            "evaluate": {"controller": controller_pattern(rollout=False)},
            "evaluate_rollout": {"controller": controller_pattern(rollout=True)},
            "evaluate_rollout_grid": {"controller": controller_pattern(rollout=True)},
            "joint_residuals": {"subset": SUBSET_PATTERN},
            "cell_figure": {"figure": "|".join(figure_registry.cell_figures())},
            "subset_cells": {"size": FIELD_PATTERNS["size"], "last": FIELD_PATTERNS["last"]},
            "draw_cells": {"index": FIELD_PATTERNS["index"]},
            "adaptive_run": {"shift": SHIFT_PATTERN}}[rule]

# Figures by name that a rule of their own draws (the cell figures go to cell_figure, a member's to
# member_figures); tables likewise.
_FIGURE_RULES = {"fig3b_certificate": "fig3b_certificate", "fig4_env": "fig4_env", "value_slice": "value_slice",
                 "coverage_validity": "coverage_validity", "subsets": "subsets_table", "draws": "draws_table",
                 "adaptive": "adaptive_table"}
_TABLE_RULES = {"table1": "table1", "table2": "table2", "risk": "risk_table", "subsets": "subsets_table",
                "primary": "primary_table",
                "deployment": "deployment_table", "draws": "draws_table", "adaptive": "adaptive_table"}
_BY_KIND = {"member": "train", "training_log": "train", "calibration": "calibrate", "fresh": "calibrate",
            "joint_residuals": "joint_residuals", "quantile": "quantile", "member_quantiles": "quantiles",
            "nominal_cell": "evaluate_nominal", "cell": "evaluate", "deployed": "evaluate",
            "selection": "evaluate_selection", "eval_summary": "eval_summary", "certificate": "certify",
            "certify_summary": "certify_summary", "coverage": "coverage_audit", "coverage_summary": "coverage_summary",
            "deployment_audit": "deployment_audit", "deployment_summary": "deployment_summary", "risk": "risk",
            "subset_job": "subset_cells", "draw_job": "draw_cells", "draws": "draws_table",
            "adaptive_trials": "adaptive_run",
            "primary_plan": "primary_plan", "primary_cell": "evaluate_primary",
            "known_answer": "known_answer", "safe_sets": "known_answer", "page": "results_page",
            "findings": "findings", "comparison": "compare_reference"}
# The wildcards of each rule that has any, as its outputs name them.
_WILDCARDS = {"train": ("seed",), "calibrate": ("seed",), "quantile": ("seed", "alpha"), "quantiles": ("seed",),
              "evaluate": ("controller",), "evaluate_rollout": ("controller",),
              "evaluate_rollout_grid": ("controller",), "evaluate_selection": ("controller", "alpha"),
              "certify": ("controller", "alpha"), "joint_residuals": ("subset",), "evaluate_primary": ("controller",),
              "subset_cells": ("size", "last"), "draw_cells": ("index",),
              "adaptive_run": ("shift",)}


def _part(plan, alpha) -> str:
    """Which rule of a mode calibrated by rollouts writes its files at ``alpha``: ``""`` for `all`'s alphas
    (Plan.rollout_alphas), ``"_grid"`` for the rest of the grid."""
    return "" if field_text(alpha) in plan.rollout_alphas else "_grid"


def producer(plan, path: str) -> tuple[str, tuple[tuple[str, str], ...]]:
    """The rule and the wildcards (sorted ``(name, text)`` pairs) of the job that writes ``path``."""
    found = plan.layout.parse(path)
    kind, fields = found.kind, found.fields
    if kind == "owner_quantile":
        owner, alpha = fields["owner"], field_text(fields["alpha"])
        for mode in MODES:
            if mode != PAPER_MODE and owner.endswith(f"_{mode}"):
                if MODES[mode].online:
                    raise ValueError(f"{path}: mode {mode!r} has no quantile file; its threshold moves online")
                who = owner[: -len(mode) - 1]
                if MODES[mode].closed_loop:
                    return f"closed_loop_quantiles{_part(plan, alpha)}", (("mode", mode), ("owner", who))
                subset = subset_label(parse_owner(who)[1])
                return "ensemble_quantiles", (("alpha", alpha), ("mode", mode), ("subset", subset))
        raise ValueError(f"{path}: no calibration mode writes the quantiles of {owner!r}")
    if kind == "figure":
        name = fields["name"]
        if name in figure_registry.cell_figures():
            return "cell_figure", (("figure", name),)
        controller, _, figure = name.rpartition("_")
        if figure in ("training", "scores"):  # a member's figure: member_figure(seed, kind)
            return "member_figures", (("seed", str(parse_controller(controller).members[0])),)
        return _FIGURE_RULES[name], ()
    if kind == "table":
        return _TABLE_RULES[fields["name"]], ()
    rule = _BY_KIND[kind]
    if rule == "evaluate" and MODES[parse_controller(fields["controller"]).mode].closed_loop:
        rule = f"evaluate_rollout{_part(plan, fields['alpha'])}"
    return rule, tuple(sorted((name, field_text(fields[name])) for name in _WILDCARDS.get(rule, ())))
