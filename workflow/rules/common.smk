# Names, paths and input functions shared by the stage files.

from hjcp.evaluate.names import (
    CONTROLLER_PATTERN,
    alpha_label,
    configuration,
    configuration_label,
    parse_controller,
    parse_subset,
    subset_label,
)
from hjcp.evaluate.coverage import audit_policies
from hjcp.safety.modes import MODES, PAPER_MODE, member_modes, ordered as in_mode_order, score_modes, suffix_pattern
from hjcp.pipeline.provenance import code_digest, commit as checkout_commit, tracked
from hjcp.safety.strategies import ordered as in_registry_order
from hjcp.evaluate.draws import choose_draws, draw_jobs
from hjcp.evaluate.subsets import subset_jobs, subsets_of_job
from hjcp.systems import KNOWN_ANSWER_SYSTEMS, SCENE_FIGURE_SYSTEMS
from hjcp.pipeline.config import checkpoint_selection, training_recipe
from hjcp.pipeline.config_checks import config_problems

R = config["results"].rstrip("/")
SEEDS = [int(s) for s in config["seeds"]]
ALPHAS = [alpha_label(a) for a in config["alphas"]]
TABLE_ALPHA = alpha_label(config["tables"]["alpha"])
CERT_ALPHA = alpha_label(config["certify"]["alpha"])
SUBSETS = [subset_label(parse_subset(s)) for s in config["evaluation"]["subsets"]]
STRATEGIES = list(config["evaluation"]["strategies"])
TABLE_STRATEGIES = in_registry_order(STRATEGIES)  # tables and figures list strategies in the registry's order
EVAL_MODES = in_mode_order(config["evaluation"]["modes"])
OTHER_MODES = [m for m in EVAL_MODES if m != PAPER_MODE]
# The modes computed from calibration scores alone; the others calibrate by rollouts of the deployed filter, one
# job per member or ensemble (rule closed_loop_quantiles), and are too dear for every subset.
SCORE_MODES = score_modes(EVAL_MODES)
ROLLOUT_MODES = [m for m in EVAL_MODES if MODES[m].closed_loop]
# The deployment target's modes (rollout modes, for every member and the full ensemble; outside `all`).
DEPLOY_MODES = [m for m in in_mode_order(config["deployment"]["modes"]) if m not in EVAL_MODES]
# Each ensemble configuration (a strategy in a mode) as tables and figures name it, mode by mode.
CONFIGURATIONS = [configuration(st, m) for m in EVAL_MODES for st in TABLE_STRATEGIES]
SUBSET_PATTERN = r"\d+(?:(?:-|\+)\d+)*"
MODE_SUFFIX_PATTERN = suffix_pattern()
SCORE_MODE_PATTERN = "|".join(m for m in score_modes(MODES) if m != PAPER_MODE) or "(?!)"
ROLLOUT_MODE_PATTERN = "|".join(m for m in MODES if MODES[m].closed_loop) or "(?!)"
FULL = subset_label(SEEDS)
TRIALS = config["evaluation"]["trials"]
# Sorted, so that reordering keys in a config file does not count as a parameter change;
# logging-only keys (train.log_every) are no parameter at all.
ENV = tracked("env", config["env"])
DEVICE = config["device"]
SYSTEM = config["env"]["system"]
PAPER_SYSTEM = SYSTEM == "highway"  # the paper's numbers sit beside ours only on the paper's system


def library_code(entry):
    """A rule's ``code`` parameter: the hjcp code its job runs, so that a change there reruns it."""
    return code_digest(entry, "hjcp.pipeline.jobs:job")


def _check_config():
    problems = config_problems(config)  # the same checks as the CLI's (hjcp.pipeline.config_checks.validate_config)
    if problems:
        raise ValueError("invalid config:\n  " + "\n  ".join(problems))


_check_config()
# The running system's recipe with train:'s overrides (hjcp.pipeline.config.training_recipe), as tracked above.
TRAIN = tracked("train", training_recipe(config))
# The alpha curve on which select_by: curve chooses each member's checkpoint (empty under select_by: success).
SELECTION = checkpoint_selection(config)

MEMBER_CONTROLLERS = [f"member{s}" for s in SEEDS]
# Each member in every mode besides the paper's that calibrates one member (member3_closed_loop).
MEMBER_MODE_CONTROLLERS = [f"member{s}_{m}" for m in member_modes(EVAL_MODES) for s in SEEDS]
# The paper's mode for every subset, the other modes for the full ensemble, each at every alpha. Every
# subset in every mode is in the subsets stage (at tables.alpha), so Table 2 keeps the paper's mode.
ENSEMBLE_CONTROLLERS = [f"ensemble{sub}_{st}" for sub in SUBSETS for st in STRATEGIES] + [
    f"ensemble{FULL}_{configuration(st, m)}" for m in OTHER_MODES for st in STRATEGIES
]
# One subsets job per size and highest seed: each waits only for the members it uses.
SUBSET_JOBS = subset_jobs(SEEDS) if config["subsets"]["all"] else []
# Every member and the full ensemble in every mode and strategy: what the coverage audit and the risk stage cover.
COVERAGE_POLICIES = audit_policies(SEEDS, TABLE_STRATEGIES, EVAL_MODES)
RISK_POLICIES = COVERAGE_POLICIES
CERT_POLICIES = []
for _policy in config["certify"]["policies"]:
    for _name in MEMBER_CONTROLLERS if _policy == "members" else [parse_controller(_policy).name]:
        if _name not in CERT_POLICIES:
            CERT_POLICIES.append(_name)


wildcard_constraints:
    seed=r"\d+",
    alpha=r"\d+(\.\d+)?(e-?\d+)?",
    controller=CONTROLLER_PATTERN,


def member_file(seed):
    return f"{R}/members/seed{seed}.pt"


def quantile_file(seed, alpha):
    return f"{R}/quantiles/seed{seed}/alpha{alpha}.json"


def cell_file(controller, alpha):
    if controller == "nominal":
        return f"{R}/eval/cells/nominal.csv"
    return f"{R}/eval/cells/{controller}/alpha{alpha}.csv"


def deployed_file(controller, alpha):
    """A cell's coverage (b) states, which the evaluate job writes beside the cell."""
    return f"{R}/eval/deployed/{controller}/alpha{alpha}.csv"


def controller_seeds(controller):
    return list(parse_controller(controller).members)


def joint_residuals_file(subset):
    return f"{R}/calibration/ensemble{subset}_joint.csv"


def ensemble_quantile_file(subset, mode, alpha):
    return f"{R}/quantiles/ensemble{subset}_{mode}/alpha{alpha}.json"


def _quantiles_at(spec, alpha):
    """A controller's quantile files at one alpha: each member's in the paper's mode, else the ensemble's one
    file in its mode."""
    if spec.quantiles_per_member:
        return [quantile_file(s, alpha) for s in spec.members]
    return [owner_quantile_file(spec.quantile_owner, alpha)]


def owner_quantile_file(owner, alpha):
    """The quantile file of a member or ensemble in a mode other than the paper's (``ControllerSpec.quantile_owner``)."""
    return f"{R}/quantiles/{owner}/alpha{alpha}.json"


def rollout_quantile_owners(modes):
    """Every member and the full ensemble in each of ``modes`` calibrated by rollouts, as ``quantile_owner``
    names them."""
    modes = [m for m in modes if MODES[m].closed_loop]
    owners = [f"member{s}_{m}" for m in modes if MODES[m].for_members for s in SEEDS]
    return owners + ([f"ensemble{FULL}_{m}" for m in modes] if len(SEEDS) > 1 else [])


def audit_stored(modes):
    """alpha -> owner -> the quantile file that a coverage audit of ``modes`` reads for a mode calibrated by
    rollouts."""
    return {
        float(alpha): {o: owner_quantile_file(o, alpha) for o in rollout_quantile_owners(modes)} for alpha in ALPHAS
    }


def policy_inputs(wildcards):
    """Members and quantiles that a controller at one alpha reads."""
    spec = parse_controller(wildcards.controller)
    return {"members": [member_file(s) for s in spec.members], "quantiles": _quantiles_at(spec, wildcards.alpha)}


def quantiles_by_alpha(controller):
    """alpha -> the quantile files a controller reads at that alpha, for every alpha in ``ALPHAS``."""
    spec = parse_controller(controller)
    return {float(alpha): _quantiles_at(spec, alpha) for alpha in ALPHAS}


def controller_inputs(wildcards):
    """Members and quantiles of a controller's evaluate job: every alpha's quantile files."""
    spec = parse_controller(wildcards.controller)
    return {
        "members": [member_file(s) for s in spec.members],
        "quantiles": [q for files in quantiles_by_alpha(wildcards.controller).values() for q in files],
    }


def cells_by_alpha(controller):
    """alpha -> a controller's evaluation cell, for every alpha in ``ALPHAS``."""
    return {float(alpha): cell_file(controller, alpha) for alpha in ALPHAS}


def deployed_by_alpha(controller):
    """alpha -> the file of a controller's coverage (b) states, for every alpha in ``ALPHAS``."""
    return {float(alpha): deployed_file(controller, alpha) for alpha in ALPHAS}


def ensemble_quantile_inputs(wildcards):
    seeds = parse_subset(wildcards.subset)
    return {
        "calibrations": [f"{R}/calibration/seed{s}.csv" for s in seeds],
        "joint": [joint_residuals_file(wildcards.subset)] if MODES[wildcards.mode].needs_joint else [],
    }


def rollout_quantile_inputs(wildcards):
    """A closed-loop calibration's inputs: a member's file and calibration set (its q_0), or an ensemble's
    members and joint residuals (its scales and q_0)."""
    if wildcards.owner.startswith("member"):
        seeds = controller_seeds(wildcards.owner)
        return {
            "members": [member_file(s) for s in seeds],
            "calibrations": [f"{R}/calibration/seed{s}.csv" for s in seeds],
            "joint": [],
        }
    seeds = parse_subset(wildcards.owner[len("ensemble") :])
    return {
        "members": [member_file(s) for s in seeds],
        "calibrations": [],
        "joint": [joint_residuals_file(subset_label(seeds))],
    }


def evaluation_cells():
    cells = [cell_file("nominal", None)]
    for alpha in ALPHAS:
        cells += [cell_file(c, alpha) for c in MEMBER_CONTROLLERS + MEMBER_MODE_CONTROLLERS + ENSEMBLE_CONTROLLERS]
    return cells


TABLE_EXTS = ("csv", "md", "tex")


def figure_files(stem, **report_args):
    """A figure's pdf and png; only the png goes into the HTML report, so each figure shows there once."""
    return [f"{stem}.pdf", report(f"{stem}.png", **report_args)]


def table1_cells(wildcards):
    controllers = MEMBER_CONTROLLERS + [f"ensemble{FULL}_{c}" for c in CONFIGURATIONS]
    return [cell_file(c, TABLE_ALPHA) for c in controllers] + [cell_file("nominal", None)]


def table2_cells(wildcards):
    cells = []
    for subset in SUBSETS:
        seeds = parse_subset(subset)
        cells += [cell_file(f"member{s}", TABLE_ALPHA) for s in seeds]
        cells += [cell_file(f"ensemble{subset}_{st}", TABLE_ALPHA) for st in TABLE_STRATEGIES]
    return sorted(set(cells))


def table2_selection_cells(wildcards):
    seeds = sorted({s for subset in SUBSETS for s in parse_subset(subset)})
    return [f"{R}/eval/selection/member{s}/alpha{TABLE_ALPHA}.csv" for s in seeds]


def table_names():
    return ["table1", "table2"]


def figure_names():
    scene = ["fig4_env", "value_slice"] if SYSTEM in SCENE_FIGURE_SYSTEMS else []
    return [*CELL_FIGURES, "fig3b_certificate", *scene, "coverage_validity"] + [
        f"member{s}_{kind}" for s in SEEDS for kind in ("training", "scores")
    ]


# What `all` builds beyond the core outputs below: each stage's file adds its own, beside its rules, so that a
# new stage is its rule file, its script and its library code.
STAGE_OUTPUTS = []


def all_outputs():
    return (
        [f"{R}/quantiles/seed{s}.json" for s in SEEDS]
        + [f"{R}/eval/summary.csv", f"{R}/certify/summary.csv"]
        + [f"{R}/tables/{t}.{ext}" for t in table_names() for ext in ("csv", "md", "tex")]
        + [f"{R}/figures/{f}.{ext}" for f in figure_names() for ext in ("pdf", "png")]
        + STAGE_OUTPUTS
    )


RESULTS_PAGE = f"{R}/index.html"


def page_tables(wildcards):
    """The results page's tables: the paper's first, then ours, then the stages' summaries."""
    tables = [p for p in all_outputs() if p.endswith(".csv")]
    return sorted(tables, key=lambda p: (f"{R}/tables/" not in p, f"{R}/tables/table" not in p))


def page_figures(wildcards):
    return [p for p in all_outputs() if p.endswith(".png")]


def train_priority(wildcards):
    """Above every other rule (calibrate has 1), and highest for the lowest seed of ``seeds``."""
    ordered = sorted(SEEDS)
    seed = int(wildcards.seed)
    return 2 + len(ordered) - 1 - ordered.index(seed) if seed in ordered else 2  # a draws pool's extra seeds last


def subset_job_file(size, last):
    return f"{R}/subsets/size{size}_last{last}.csv"


def subset_job_seeds(wildcards):
    """The members a subsets job loads: every seed up to its highest."""
    return [s for s in SEEDS if s <= int(wildcards.last)]


def subset_job_joints(wildcards):
    """The joint residuals a subsets job reads: the full ensemble's, in the job that holds it (every other
    subset is calibrated jointly on states of its own)."""
    full = tuple(SEEDS)
    if (
        int(wildcards.size) == len(full)
        and int(wildcards.last) == max(full)
        and any(MODES[m].needs_joint for m in SCORE_MODES)
    ):
        return {FULL: joint_residuals_file(FULL)}
    return {}


def subset_job_cells(wildcards):
    """The evaluate stage's cells at tables.alpha that a subsets job reads instead of running them again: every
    ensemble of the job that the evaluate stage has, in each mode and strategy of the subsets table."""
    if TABLE_ALPHA not in ALPHAS:
        return {}
    cells = {}
    for subset in subsets_of_job(SEEDS, int(wildcards.size), int(wildcards.last)):
        for mode in SCORE_MODES:
            for strategy in TABLE_STRATEGIES:
                controller = f"ensemble{subset_label(subset)}_{configuration(strategy, mode)}"
                if controller in ENSEMBLE_CONTROLLERS:
                    cells[controller] = cell_file(controller, TABLE_ALPHA)
    return cells


# The draws target (draws.smk): its pool, its draws and their jobs.
DRAW_POOL = [int(s) for s in config["draws"]["pool"]]
DRAWS = choose_draws(DRAW_POOL, config["draws"]["size"], config["draws"]["count"], config["draws"]["seed"])
DRAW_JOBS = draw_jobs(DRAWS, config["draws"]["per_job"])


def draw_job_seeds(wildcards):
    """The pool members that one draws job loads: every seed of its draws."""
    return sorted({s for draw in DRAW_JOBS[int(wildcards.index)] for s in draw})


def risk_plan(wildcards=None):
    """Each risk policy's files: its members, and alpha -> its quantile files and its evaluation cell, on which
    Learn then Test selects."""
    return {
        policy: {
            "members": [member_file(s) for s in parse_controller(policy).members],
            "quantiles": quantiles_by_alpha(policy),
            "cells": cells_by_alpha(policy),
        }
        for policy in RISK_POLICIES
    }


def risk_inputs(wildcards):
    """Every file of ``risk_plan``, once each."""
    files = {"members": [], "quantiles": [], "cells": []}
    for entry in risk_plan().values():
        found = {
            "members": entry["members"],
            "cells": list(entry["cells"].values()),
            "quantiles": [q for qs in entry["quantiles"].values() for q in qs],
        }
        for key, paths in found.items():
            files[key] += [p for p in paths if p not in files[key]]
    return files


def audit_deployed(policies=None):
    """alpha -> policy -> the coverage (b) states that the evaluate job of each audited policy wrote."""
    return {float(alpha): {c: deployed_file(c, alpha) for c in (policies or COVERAGE_POLICIES)} for alpha in ALPHAS}
