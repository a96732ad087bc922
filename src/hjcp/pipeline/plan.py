"""The workflow's plan: what a validated config runs, and every job's inputs and outputs, as library code.

``Plan(config)`` lists every controller, cell, subsets and draws job, risk and certificate policy that the
config asks for, and, for each of the workflow's rules, its outputs (``outputs``) and its inputs (``inputs``)
given the rule's wildcards. ``workflow/rules/common.smk`` builds one plan and each rule reads both from it,
so the Snakefile holds no planning of its own; ``jobs`` walks the same rules from a target to the jobs it
needs, as Snakemake does, which is how the tests check a plan in milliseconds (and one dry run per config
checks that the Snakefile plans the same jobs). Every path comes from ``hjcp.core.layout`` and every
controller name from ``hjcp.evaluate.names``.

Torch-free: every job's process parses the Snakefile, and with it this module.
"""

from __future__ import annotations

from dataclasses import dataclass

from hjcp.core.layout import Layout, alpha_label
from hjcp.evaluate.coverage import audit_policies
from hjcp.evaluate.draws import choose_draws, draw_jobs
from hjcp.evaluate.names import (configuration_label, ensemble_name, member_name, owner_name,
                                 parse_configuration, parse_controller, parse_owner, parse_subset, subset_label)
from hjcp.pipeline.config_checks import adaptive_shifts, ensemble_configurations, primary_configurations
from hjcp.evaluate.subsets import subset_jobs, subsets_of_job
from hjcp.pipeline.rules import FIGURE_EXTS, RULES, SUMMARY_EXTS, TABLE_EXTS, TARGETS, member_figure, producer
from hjcp.report import figures as figure_registry
from hjcp.safety import strategies as strategy_registry
from hjcp.safety.modes import (MODES, PAPER_MODE, member_modes, ordered as in_mode_order, rollout_modes,
                               score_modes)
from hjcp.systems import KNOWN_ANSWER_SYSTEMS, SCENE_FIGURE_SYSTEMS


@dataclass(frozen=True)
class Job:
    """One planned job: its rule, its wildcards, and every file it writes and reads."""

    rule: str
    wildcards: tuple[tuple[str, str], ...]
    outputs: tuple[str, ...]
    inputs: tuple[str, ...]


def _flat(files) -> list[str]:
    """The paths of a rule's ``input``/``output`` mapping (or list, or path), in order."""
    if isinstance(files, str):
        return [files]
    if isinstance(files, dict):
        return [p for value in files.values() for p in _flat(value)]
    return [p for value in files for p in _flat(value)]


class Plan:
    """Everything a validated config (``hjcp.pipeline.config_checks.validate_config``, defaults filled) plans."""

    def __init__(self, config: dict):
        c = self.config = config
        self.layout = Layout(c["results"])
        self.seeds = [int(s) for s in c["seeds"]]
        self.alphas = [alpha_label(a) for a in c["alphas"]]
        self.table_alpha = alpha_label(c["tables"]["alpha"])
        self.cert_alpha = alpha_label(c["certify"]["alpha"])
        self.subsets = [subset_label(parse_subset(s)) for s in c["evaluation"]["subsets"]]
        self.strategies = list(c["evaluation"]["strategies"])
        self.table_strategies = strategy_registry.ordered(self.strategies)  # tables and figures: registry order
        self.eval_modes = in_mode_order(c["evaluation"]["modes"])
        self.other_modes = [m for m in self.eval_modes if m != PAPER_MODE]
        # The modes computed from calibration scores alone; the others calibrate by rollouts of the deployed
        # filter, one job per member or ensemble (rule closed_loop_quantiles), and are too dear for every subset.
        self.score_modes = score_modes(self.eval_modes)
        # The alphas at which `all` runs the rollout modes of eval_modes: every alpha, or (their cost) Table 1's
        # and the certificate's; the deployment target runs them at the rest of the grid (grid_alphas).
        self.rollout_alphas = (self.alphas if c["evaluation"]["rollout_every_alpha"] else
                               [a for a in self.alphas if a in (self.table_alpha, self.cert_alpha)])
        self.grid_alphas = [a for a in self.alphas if a not in self.rollout_alphas]
        # The deployment target's modes: rollout modes, for every member and the full ensemble, at every alpha:
        # those of deployment.modes that `all` lacks, and every one of evaluation.modes that `all` runs at
        # rollout_alphas only (whether deployment.modes names it or not, so that no alpha of the grid goes unrun).
        rollout_in_all = rollout_modes(self.eval_modes) if self.grid_alphas else []
        self.deploy_modes = in_mode_order({*(m for m in c["deployment"]["modes"] if m not in self.eval_modes),
                                           *rollout_in_all})
        # Each ensemble configuration (a strategy in a mode), mode by mode: its key as tables name it, and the full
        # ensemble under it (Table 1, Fig. 3a).
        self.configurations = ensemble_configurations(c)
        self.full = subset_label(self.seeds)
        self.trials = c["evaluation"]["trials"]
        self.system = c["env"]["system"]
        self.paper_system = self.system == "highway"  # the paper's numbers sit beside ours on its system only
        self.main_strategy = self.table_strategies[0]  # Figs. 2, 3b and 4: the paper's multiple

        self.member_controllers = [member_name(s) for s in self.seeds]
        # Each member in every mode besides the paper's that calibrates one member (member3_closed_loop).
        self.member_mode_controllers = [member_name(s, m) for m in member_modes(self.eval_modes) for s in self.seeds]
        # The paper's mode for every subset, the other modes for the full ensemble, each at every alpha. Every
        # subset in every mode is in the subsets stage (at tables.alpha), so Table 2 keeps the paper's mode.
        self.ensemble_controllers = (
            [ensemble_name(parse_subset(sub), st) for sub in self.subsets for st in self.strategies]
            + [ensemble_name(self.seeds, st, m) for m in self.other_modes for st in self.strategies])
        self.full_ensembles = [ensemble_name(self.seeds, *parse_configuration(k)) for k in self.configurations]
        self.ensemble_main = ensemble_name(self.seeds, self.main_strategy)
        # One subsets job per size and highest seed: each waits only for the members it uses.
        self.subset_jobs = subset_jobs(self.seeds) if c["subsets"]["all"] else []
        # Every member and the full ensemble in every mode and strategy: what the coverage audit and the risk
        # stage cover; the deployment target's policies likewise, in its modes.
        self.coverage_policies = audit_policies(self.seeds, self.table_strategies, self.eval_modes)
        self.risk_policies = self.coverage_policies
        self.deploy_policies = audit_policies(self.seeds, self.table_strategies, self.deploy_modes, paper_rows=False)
        self.cert_policies = []
        for policy in c["certify"]["policies"]:
            for name in self.member_controllers if policy == "members" else [parse_controller(policy).name]:
                if name not in self.cert_policies:
                    self.cert_policies.append(name)
        # The primary family: the full ensemble in each of its configurations against its best member, on a
        # stream of its own (every member runs there, since the best is chosen from the data).
        self.primary_configurations = primary_configurations(c) if len(self.seeds) > 1 else []
        self.primary_ensembles = [name for key, name in zip(self.configurations, self.full_ensembles)
                                  if key in self.primary_configurations]
        self.primary_controllers = self.primary_ensembles + (self.member_controllers if self.primary_ensembles else [])
        # A reference run's folder of tables that `all` compares this run with (hjcp.report.compare), or None.
        self.reference = c.get("reference")
        d = c["draws"]
        self.draw_pool = [int(s) for s in d["pool"]]
        self.draws = choose_draws(self.draw_pool, d["size"], d["count"], d["seed"])
        self.draw_jobs = draw_jobs(self.draws, d["per_job"])
        self.draw_modes = in_mode_order(d["modes"])
        # The adaptive target: one sequence per distribution (the training one, "none", then each shift of the
        # system's), each against the fixed modes' thresholds at tables.alpha
        self._adaptive_shifts = adaptive_shifts(c)
        self.adaptive_shifts = list(self._adaptive_shifts)
        self.adaptive_tested = [owner_name("member", (s,), "closed_loop_tested") for s in self.seeds] + (
            [owner_name("ensemble", self.seeds, "closed_loop_tested")] if len(self.seeds) > 1 else [])

    # -- what is evaluated ------------------------------------------------------------------------

    def quantile_files(self, controller: str, alpha) -> list[str]:
        """A controller's quantile files at one alpha: each member's in the paper's mode, else the one file of
        its member or ensemble in its mode."""
        spec = parse_controller(controller)
        if spec.quantiles_per_member:
            return [self.layout.quantile(s, alpha) for s in spec.members]
        return [self.layout.owner_quantile(spec.quantile_owner, alpha)]

    def member_files(self, controller: str) -> list[str]:
        return [self.layout.member(s) for s in parse_controller(controller).members]

    def alphas_of(self, controller: str) -> list[str]:
        """The alphas at which `all` evaluates a controller: every alpha, or ``rollout_alphas`` for one whose
        mode calibrates by rollouts."""
        return self.rollout_alphas if MODES[parse_controller(controller).mode].closed_loop else self.alphas

    def evaluation_cells(self) -> list[str]:
        controllers = self.member_controllers + self.member_mode_controllers + self.ensemble_controllers
        return [self.layout.cell("nominal")] + [self.layout.cell(c, a) for a in self.alphas for c in controllers
                                                if a in self.alphas_of(c)]

    def rollout_owners(self, modes) -> list[str]:
        """Every member and the full ensemble in each of ``modes`` calibrated by rollouts, as their quantile
        files name them (``member3_closed_loop``, ``ensemble1-5_closed_loop``)."""
        modes = rollout_modes(modes)
        owners = [owner_name("member", (s,), m) for m in modes if MODES[m].for_members for s in self.seeds]
        return owners + ([owner_name("ensemble", self.seeds, m) for m in modes] if len(self.seeds) > 1 else [])

    def cell_figures(self) -> dict[str, dict]:
        """The figures drawn from evaluation cells: figure -> the controllers whose cells it reads (``read``) and
        the arguments of its drawing function (``args``)."""
        seeds, full, main = self.seeds, self.full, self.main_strategy
        by_configuration = {configuration_label(key): name for key, name in zip(self.configurations, self.full_ensembles)}
        return {
            "fig2_robustness": {"read": [self.ensemble_main] + self.member_controllers,
                                "args": {"controllers": [self.ensemble_main] + self.member_controllers,
                                         "titles": [f"ensemble {full} ({main})"] + [f"member {s}" for s in seeds]}},
            "member_curves": {"read": self.member_controllers,
                              "args": {"controllers": self.member_controllers, "titles": [f"member {s}" for s in seeds],
                                       "max_violation": self.config["quality"]["max_violation"]}},
            "fig3a_strategies": {"read": list(by_configuration.values()), "args": {"controllers": by_configuration}},
        }

    def figure_names(self) -> list[str]:
        scene = ["fig4_env", "value_slice"] if self.system in SCENE_FIGURE_SYSTEMS else []
        return [*figure_registry.cell_figures(), "fig3b_certificate", *scene, "coverage_validity"] + [
            member_figure(s, kind) for s in self.seeds for kind in ("training", "scores")]

    def all_outputs(self) -> list[str]:
        """What `all` builds besides the results page, in the page's order of stages: the stages' outputs, then
        the findings and the comparison with the reference."""
        L = self.layout
        reports = [L.findings()] + ([L.comparison(e) for e in SUMMARY_EXTS] if self.reference else [])
        return self._stage_outputs() + reports

    def _stage_outputs(self) -> list[str]:
        L = self.layout
        outputs = [L.member_quantiles(s) for s in self.seeds] + [L.eval_summary(), L.certify_summary()]
        outputs += [L.table(t, e) for t in ("table1", "table2") for e in TABLE_EXTS]
        outputs += [L.figure(f, e) for f in self.figure_names() for e in FIGURE_EXTS]
        if self.system in KNOWN_ANSWER_SYSTEMS:
            outputs += [L.known_answer(e) for e in SUMMARY_EXTS] + [L.safe_sets(e) for e in FIGURE_EXTS]
        outputs += [L.coverage_summary(e) for e in SUMMARY_EXTS]
        outputs += [L.table("risk", e) for e in SUMMARY_EXTS]
        if self.primary_ensembles:
            outputs += [L.table("primary", e) for e in SUMMARY_EXTS]
        if self.subset_jobs:
            outputs += [L.table("subsets", e) for e in SUMMARY_EXTS] + [L.figure("subsets", e) for e in FIGURE_EXTS]
        return outputs

    def findings_inputs(self) -> list[str]:
        """The tables that the findings read (``hjcp.report.findings.SOURCES``), those of them that `all` builds."""
        from hjcp.report.findings import SOURCES

        built = set(self.all_tables()) | ({self.layout.primary_plan()} if self.primary_ensembles else set())
        return [p for p in (f"{self.layout.root}/{s}" for s in SOURCES.values()) if p in built]

    def reference_tables(self) -> dict[str, list[str]]:
        """What the comparison with the reference reads: the headline tables (``hjcp.report.compare.TABLES``) of
        this run, and of the reference those it holds of them (Table 1 at least); empty without a reference."""
        from pathlib import Path

        from hjcp.report.compare import TABLES

        if not self.reference:
            return {}
        built = set(self.all_tables())
        run = [p for p in (f"{self.layout.root}/{t}" for t in TABLES.values()) if p in built]
        reference = [f"{self.reference}/{t}" for t in TABLES.values()
                     if t == TABLES["table1"] or Path(self.reference, t).is_file()]
        return {"run": run, "reference": reference}

    def all_tables(self) -> list[str]:
        """The CSV tables and summaries that `all` builds, before the findings and the comparison."""
        return [p for p in self._stage_outputs() if p.endswith(".csv")]

    def page_tables(self) -> list[str]:
        """The results page's raw tables (CSV, linked): the paper's first, then ours, then the stages' summaries."""
        root = self.layout.root
        tables = [p for p in self.all_outputs() if p.endswith(".csv")]
        return sorted(tables, key=lambda p: (f"{root}/tables/" not in p, f"{root}/tables/table" not in p))

    def page_markdown(self) -> list[str]:
        """The results page's formatted tables (Markdown), in the order of ``page_tables``."""
        order = [p.removesuffix(".csv") for p in self.page_tables()]
        shown = [p for p in self._stage_outputs() if p.endswith(".md")]
        return sorted(shown, key=lambda p: order.index(p.removesuffix(".md")) if p.removesuffix(".md") in order
                      else len(order))

    def page_reports(self) -> list[str]:
        """What the results page leads with: the findings, then the comparison with the reference if any."""
        return [self.layout.findings()] + ([self.layout.comparison("md")] if self.reference else [])

    def page_figures(self) -> list[str]:
        return [p for p in self.all_outputs() if p.endswith(".png")]

    def train_priority(self, seed) -> int:
        """Above every other rule (calibrate has 1), and highest for the lowest seed of ``seeds``; a draws
        pool's extra seeds last."""
        ordered = sorted(self.seeds)
        seed = int(seed)
        return 2 + len(ordered) - 1 - ordered.index(seed) if seed in ordered else 2

    def subset_job_seeds(self, last) -> list[int]:
        """The members a subsets job loads: every seed up to its highest."""
        return [s for s in self.seeds if s <= int(last)]

    def subset_job_joints(self, size, last) -> list[str]:
        """The joint residuals a subsets job reads: the full ensemble's, in the job that holds it (every other
        subset is calibrated jointly on states of its own)."""
        if (int(size) == len(self.seeds) and int(last) == max(self.seeds)
                and any(MODES[m].needs_joint for m in self.score_modes)):
            return [self.layout.joint_residuals(self.full)]
        return []

    def subset_job_cells(self, size, last) -> list[str]:
        """The evaluate stage's cells at tables.alpha that a subsets job reads instead of running them again:
        every ensemble of the job that the evaluate stage has, in each mode and strategy of the subsets table."""
        if self.table_alpha not in self.alphas:
            return []
        return [self.layout.cell(controller, self.table_alpha)
                for subset in subsets_of_job(self.seeds, int(size), int(last)) for mode in self.score_modes
                for strategy in self.table_strategies
                if (controller := ensemble_name(subset, strategy, mode)) in self.ensemble_controllers]

    def draw_job_seeds(self, index) -> list[int]:
        """The pool members that one draws job loads: every seed of its draws."""
        return sorted({s for draw in self.draw_jobs[int(index)] for s in draw})

    def draws_of_job(self, index) -> list[list[int]]:
        """The draws of one draws job, each its members' seeds."""
        return [list(draw) for draw in self.draw_jobs[int(index)]]

    def subset_seeds(self, subset: str) -> list[int]:
        """The members of a subset label (``1-3``, ``1+3+5``)."""
        return list(parse_subset(subset))

    def rollout_seeds(self, owner: str) -> list[int]:
        """The members of a closed-loop calibration's owner (``member3``, ``ensemble1-5``)."""
        return list(parse_owner(owner)[1])

    def adaptive_shift(self, name: str) -> dict:
        """The adaptive target's distribution ``name``: its env options and initial law (``{}`` for ``none``)."""
        if name not in self._adaptive_shifts:
            raise ValueError(f"adaptive: no distribution {name!r}; the config's are {self.adaptive_shifts}")
        return self._adaptive_shifts[name]

    # -- each rule's outputs and inputs --------------------------------------------------------------

    def outputs(self, rule: str, **wildcards) -> dict:
        """The outputs of ``rule`` (``hjcp.pipeline.rules.RULES``) for ``wildcards``, named as the rule declares
        them; a wildcard given as ``"{name}"`` stays a pattern."""
        return RULES[rule].outputs(self, **wildcards)

    def inputs(self, rule: str, **wildcards) -> dict:
        """The inputs of ``rule`` for concrete ``wildcards``: named lists of paths (Snakemake's ``unpack``)."""
        return RULES[rule].inputs(self, **wildcards)

    def jobs(self, *targets: str) -> list[Job]:
        """Every job that ``targets`` (rule names without wildcards, such as ``all`` and ``known_answer``, or
        paths) need, found as Snakemake finds them: from each wanted file to the rule whose output it is, then to
        that job's inputs. The target rules themselves are jobs too."""
        done: dict[tuple, Job] = {}
        wanted = []
        for target in targets:
            if target in RULES:
                wanted.append((target, ()))
            else:
                wanted.append(producer(self, target))
        while wanted:
            rule, wildcards = wanted.pop()
            if (rule, wildcards) in done:
                continue
            kwargs = dict(wildcards)
            outputs = tuple(_flat(self.outputs(rule, **kwargs))) if rule not in TARGETS else ()
            inputs = tuple(_flat(self.inputs(rule, **kwargs)))
            done[(rule, wildcards)] = Job(rule, wildcards, outputs, inputs)
            for path in inputs:
                if path.startswith(self.layout.root + "/"):
                    wanted.append(producer(self, path))
        return list(done.values())
