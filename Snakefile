# hjcp: regenerate the tables and figures of Tabbara, Yang and Sibai (L4DC 2026).
#   snakemake -c2 all                       everything
#   snakemake -c2 results/tables/table1.md  one table and only what it needs
# Rules only unpack paths and parameters; the logic lives in src/hjcp.

import sys
from pathlib import Path

from snakemake.utils import min_version, validate

min_version("9.0")


configfile: "config.yaml"


# The library for this check and for every rule file below (workflow/rules/common.smk imports from it).
sys.path.insert(0, str(Path(workflow.basedir) / "src"))
from hjcp.core.schema import unknown_keys

# A misspelt key first, in one short line with the nearest keys: Snakemake's message quotes the whole section.
_MISSPELT = unknown_keys(config)
if _MISSPELT:
    raise ValueError("invalid config:\n  " + "\n  ".join(_MISSPELT))
validate(config, "src/hjcp/schemas/config.schema.yaml", set_default=True)


include: "workflow/rules/common.smk"
include: "workflow/rules/train.smk"
include: "workflow/rules/calibrate.smk"
include: "workflow/rules/quantiles.smk"
include: "workflow/rules/evaluate.smk"
include: "workflow/rules/certify.smk"
include: "workflow/rules/tables.smk"
include: "workflow/rules/figures.smk"
include: "workflow/rules/known_answer.smk"
include: "workflow/rules/coverage.smk"
include: "workflow/rules/risk.smk"
include: "workflow/rules/subsets.smk"
include: "workflow/rules/primary.smk"
include: "workflow/rules/findings.smk"
include: "workflow/rules/deployment.smk"
include: "workflow/rules/draws.smk"
include: "workflow/rules/adaptive.smk"
include: "workflow/rules/page.smk"


# Seconds of pandas or matplotlib each: on a cluster they run where snakemake runs, not as jobs.
localrules:
    all,
    quantile,
    quantiles,
    ensemble_quantiles,
    eval_summary,
    certify_summary,
    table1,
    table2,
    cell_figure,
    fig3b_certificate,
    member_figures,
    coverage_summary,
    coverage_validity,
    risk_table,
    subsets_table,
    primary_table,
    deployment_summary,
    deployment_table,
    deployment,
    draws_table,
    draws,
    adaptive_table,
    adaptive,
    findings,
    compare_reference,
    results_page,


rule all:
    default_target: True
    input:
        unpack(inputs("all")),
