# Input functions over the plan (hjcp.pipeline.plan): which jobs exist and what each reads and writes is planned
# there, as tested library code; the rule files take both from PLAN and add their scripts and parameters.

from hjcp.pipeline.config import checkpoint_selection, training_recipe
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


def reported_figure(files, *figures, caption_file="../report/figure.rst"):
    """A figure's pdf and png, the png in the report (so that each figure shows there once) under the category
    that the registry entries ``figures`` (hjcp.report.figures.FIGURES) share, with the caption that
    ``caption_file`` shows: by default the rule's ``caption`` parameter (``caption``)."""
    (category, subcategory), *others = {
        (registered_figure(f).category, registered_figure(f).subcategory) for f in figures
    }
    if others:
        raise ValueError(f"the figures {figures} of one rule are in different report categories")
    return [
        f if f.endswith(".pdf") else report(f, category=category, subcategory=subcategory, caption=caption_file)
        for f in files
    ]


def caption(figure):
    """A figure rule's ``caption`` parameter: its registry entry's caption, which the report shows."""
    return registered_figure(figure).caption
