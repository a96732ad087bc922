# The deployment target (`snakemake -c2 deployment`; not in `all`, for its time): every member and the full
# ensemble in the modes calibrated by rollouts of the deployed filter (deployment.modes), evaluated on the
# evaluation trials, audited at deployment with the exact tests, and set beside the paper's mode.

DEPLOY_POLICIES = audit_policies(SEEDS, TABLE_STRATEGIES, DEPLOY_MODES, paper_rows=False)
DEPLOY_AUDIT = [f"{R}/coverage/deployment/alpha{a}.csv" for a in ALPHAS]


rule deployment_audit:
    """Coverage (a) and (b) at every alpha of every policy in the deployment modes (as rule coverage_audit)."""
    input:
        members=[member_file(s) for s in SEEDS],
        calibrations=[f"{R}/calibration/seed{s}.csv" for s in SEEDS],
        fresh=[f"{R}/coverage/fresh/seed{s}.csv" for s in SEEDS],
        joint=joint_residuals_file(FULL),
        deployed=[f for by_policy in audit_deployed(DEPLOY_POLICIES).values() for f in by_policy.values()],
        stored=[f for by_owner in audit_stored(DEPLOY_MODES).values() for f in by_owner.values()],
    output:
        DEPLOY_AUDIT,
    log:
        f"{R}/logs/coverage/deployment_audit.log",
    benchmark:
        f"{R}/benchmarks/coverage/deployment_audit.tsv"
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        deployed=audit_deployed(DEPLOY_POLICIES),
        stored=audit_stored(DEPLOY_MODES),
        outs={float(a): f"{R}/coverage/deployment/alpha{a}.csv" for a in ALPHAS},
        seeds=SEEDS,
        strategies=TABLE_STRATEGIES,
        modes=DEPLOY_MODES,
        paper_rows=False,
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
        DEPLOY_AUDIT,
    output:
        report(
            multiext(f"{R}/coverage/deployment/summary", ".csv", ".md"),
            category="Coverage",
            caption="../report/coverage.rst",
        ),
    log:
        f"{R}/logs/coverage/deployment_summary.log",
    benchmark:
        f"{R}/benchmarks/coverage/deployment_summary.tsv"
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        alpha=float(TABLE_ALPHA),
        code=library_code("hjcp.pipeline.report_jobs:coverage_summary_job"),
    script:
        "../scripts/coverage_summary.py"


rule deployment_table:
    """Every member and the full ensemble in every mode at tables.alpha: trial rates, paired differences from
    the paper's mode, and the coverage tests at deployment."""
    input:
        cells=[cell_file(c, TABLE_ALPHA) for c in COVERAGE_POLICIES + DEPLOY_POLICIES],
        coverage=[f"{R}/coverage/summary.csv", f"{R}/coverage/deployment/summary.csv"],
    output:
        report(multiext(f"{R}/tables/deployment", ".csv", ".md"), category="Tables", caption="../report/deployment.rst"),
    log:
        f"{R}/logs/tables/deployment.log",
    benchmark:
        f"{R}/benchmarks/tables/deployment.tsv"
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        alpha=float(TABLE_ALPHA),
        margins=config["subsets"]["margins"],
        trials=TRIALS,
        code=library_code("hjcp.pipeline.report_jobs:deployment_table_job"),
    script:
        "../scripts/deployment_table.py"


rule deployment:
    """The deployment target: `snakemake -c2 deployment`."""
    input:
        rules.deployment_table.output,
        rules.deployment_summary.output,
