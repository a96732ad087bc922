# The deployment target (`snakemake -c2 deployment`; not in `all`, for its time): every member and the full
# ensemble in the modes calibrated by rollouts of the deployed filter (deployment.modes), at every alpha:
# closed_loop, which `all` lacks, and closed_loop_tested at the alphas that `all` leaves out
# (evaluation.rollout_every_alpha); evaluated on the evaluation trials, audited at deployment with the exact
# tests, and set beside the paper's mode and the modes of `all`.


rule deployment_audit:
    """Coverage (a) and (b) at every alpha of every policy in the deployment modes (as rule coverage_audit)."""
    input:
        unpack(inputs("deployment_audit")),
    output:
        **outputs("deployment_audit"),
    log:
        L.log("coverage", "deployment_audit"),
    benchmark:
        L.benchmark("coverage", "deployment_audit")
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        seeds=PLAN.seeds,
        strategies=PLAN.table_strategies,
        modes=PLAN.deploy_modes,
        paper_rows=False,
        rollout_alphas=None,  # every alpha
        n_cal=config["calibration"]["n_cal"],
        horizon=config["calibration"]["horizon"],
        env=ENV,
        device=DEVICE,
        code=library_code("hjcp.pipeline.ensemble_jobs:coverage_audit_job"),
    script:
        "../scripts/coverage_audit.py"


rule deployment_summary:
    """The deployment audit at every alpha in one table, with its tests, and its Markdown view at tables.alpha."""
    input:
        unpack(inputs("deployment_summary")),
    output:
        summary=report(outputs("deployment_summary")["summary"], category="Coverage", caption="../report/coverage.rst"),
    log:
        L.log("coverage", "deployment_summary"),
    benchmark:
        L.benchmark("coverage", "deployment_summary")
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        alpha=float(PLAN.table_alpha),
        code=library_code("hjcp.pipeline.report_jobs:coverage_summary_job"),
    script:
        "../scripts/coverage_summary.py"


rule deployment_table:
    """Every member and the full ensemble in every mode at tables.alpha: trial rates, paired differences from
    the paper's mode, and the coverage tests at deployment."""
    input:
        unpack(inputs("deployment_table")),
    output:
        table=report(outputs("deployment_table")["table"], category="Tables", caption="../report/deployment.rst"),
    log:
        L.log("tables", "deployment"),
    benchmark:
        L.benchmark("tables", "deployment")
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        alpha=float(PLAN.table_alpha),
        margins=config["subsets"]["margins"],
        trials=PLAN.trials,
        code=library_code("hjcp.pipeline.report_jobs:deployment_table_job"),
    script:
        "../scripts/deployment_table.py"


rule deployment:
    """The deployment target: `snakemake -c2 deployment`."""
    input:
        unpack(inputs("deployment")),
