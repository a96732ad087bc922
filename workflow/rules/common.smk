# Input functions over the plan (hjcp.pipeline.plan): which jobs exist and what each reads and writes is planned
# there, as tested library code; the rule files take both from PLAN and add their scripts and parameters.

from hjcp.pipeline.config import checkpoint_selection, closed_loop_settings, training_recipe
from hjcp.pipeline.config_checks import config_problems
from hjcp.pipeline.plan import Plan
from hjcp.pipeline.provenance import code_digest, commit as checkout_commit, tracked
from hjcp.pipeline.rules import WILDCARD_PATTERNS, rule_patterns
from hjcp.report.figures import figure as registered_figure

_PROBLEMS = config_problems(config)  # the same checks as the CLI's (hjcp.pipeline.config_checks.validate_config)
if _PROBLEMS:
    raise ValueError("invalid config:\n  " + "\n  ".join(_PROBLEMS))

PLAN = Plan(config)
L = PLAN.layout
# Sorted, so that reordering keys in a config file does not count as a parameter change; logging-only keys
# (train.log_every) are no parameter at all.
ENV = tracked("env", config["env"])
DEVICE = config["device"]
# The running system's recipe with train:'s overrides (hjcp.pipeline.config.training_recipe), as tracked above.
TRAIN = tracked("train", training_recipe(config))
# The alpha curve on which the curve rule chooses each member's checkpoint (empty under the success rule).
SELECTION = checkpoint_selection(config)
# What every calibration by rollouts reads of the deployment section (not its modes), sorted.
CLOSED_LOOP = closed_loop_settings(config)


wildcard_constraints:
    **WILDCARD_PATTERNS,


def library_code(entry):
    """A rule's ``code`` parameter: the hjcp code its job runs, so that a change there reruns it."""
    return code_digest(entry, "hjcp.pipeline.jobs:job")


def inputs(rule):
    """The input function of ``rule``: the plan's inputs for a job's wildcards."""
    return lambda wildcards: PLAN.inputs(rule, **dict(wildcards.items()))


def outputs(rule, *wildcards):
    """The plan's outputs of ``rule``, each wildcard named in ``wildcards`` left as Snakemake's pattern."""
    return PLAN.outputs(rule, **{name: f"{{{name}}}" for name in wildcards})


def reported_figure(files, figure, caption=None):
    """A figure's pdf and png, the png in the report (so that each figure shows there once) under its registry
    entry's category (hjcp.report.figures.FIGURES) and caption file (hjcp.report.figures.caption_files; a
    rule that draws several figures names its own)."""
    entry = registered_figure(figure)
    caption = caption or f"../report/figures/{figure}.rst"
    return [
        f if f.endswith(".pdf") else report(f, category=entry.category, subcategory=entry.subcategory, caption=caption)
        for f in files
    ]
