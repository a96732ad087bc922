# The coverage audit (hjcp.evaluate.coverage): how often the bound that released pi_nom held, on fresh
# calibration-like states (a) and at deployment (b), for members and the full ensemble per mode.

STAGE_OUTPUTS += [f"{R}/coverage/summary.{ext}" for ext in ("csv", "md")]


rule joint_residuals:
    """An ensemble's residuals at its own q = 0 switching states: the joint mode's calibration set, and fresh
    states for the ensemble's coverage (a)."""
    input:
        lambda wc: [member_file(s) for s in parse_subset(wc.subset)],
    output:
        joint_residuals_file("{subset}"),
    log:
        f"{R}/logs/calibration/joint_{{subset}}.log",
    benchmark:
        f"{R}/benchmarks/calibration/joint_{{subset}}.tsv"
    wildcard_constraints:
        subset=SUBSET_PATTERN,
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        seeds=lambda wc: list(parse_subset(wc.subset)),
        n_cal=config["calibration"]["n_cal"],
        n_fresh=config["coverage"]["n_fresh"],
        horizon=config["calibration"]["horizon"],
        env=ENV,
        device=DEVICE,
        code=library_code("hjcp.pipeline.jobs:joint_residuals_job"),
    script:
        "../scripts/joint_residuals.py"


rule coverage_audit:
    """Coverage (a) and (b) at every alpha, for every member and the full ensemble in every mode and strategy;
    (b) on the states that the evaluate jobs drew from the evaluation trials. One job for all alphas: adding an
    alpha reruns every evaluate job, and with it every alpha's (b) states, so a job per alpha would rerun no
    less; and one job computes a member's V* of a state once where several policies deployed at it."""
    input:
        members=[member_file(s) for s in SEEDS],
        calibrations=[f"{R}/calibration/seed{s}.csv" for s in SEEDS],
        fresh=[f"{R}/coverage/fresh/seed{s}.csv" for s in SEEDS],
        joint=joint_residuals_file(FULL),
        deployed=[f for by_policy in audit_deployed().values() for f in by_policy.values()],
        stored=[f for by_owner in audit_stored(EVAL_MODES).values() for f in by_owner.values()],
    output:
        [f"{R}/coverage/alpha{a}.csv" for a in ALPHAS],
    log:
        f"{R}/logs/coverage/audit.log",
    benchmark:
        f"{R}/benchmarks/coverage/audit.tsv"
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        deployed=audit_deployed(),
        stored=audit_stored(EVAL_MODES),
        outs={float(a): f"{R}/coverage/alpha{a}.csv" for a in ALPHAS},
        seeds=SEEDS,
        strategies=TABLE_STRATEGIES,
        modes=EVAL_MODES,
        paper_rows=True,
        n_cal=config["calibration"]["n_cal"],
        horizon=config["calibration"]["horizon"],
        env=ENV,
        device=DEVICE,
        code=library_code("hjcp.pipeline.ensemble_jobs:coverage_audit_job"),
    script:
        "../scripts/coverage_audit.py"


rule coverage_summary:
    """Every alpha's audit in one table, and its Markdown view at tables.alpha."""
    input:
        [f"{R}/coverage/alpha{a}.csv" for a in ALPHAS],
    output:
        report(multiext(f"{R}/coverage/summary", ".csv", ".md"), category="Coverage", caption="../report/coverage.rst"),
    log:
        f"{R}/logs/coverage/summary.log",
    benchmark:
        f"{R}/benchmarks/coverage/summary.tsv"
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        alpha=float(TABLE_ALPHA),
        code=library_code("hjcp.pipeline.report_jobs:coverage_summary_job"),
    script:
        "../scripts/coverage_summary.py"


rule coverage_validity:
    """The validity figure: coverage against 1 - alpha, the diagonal drawn."""
    input:
        f"{R}/coverage/summary.csv",
    output:
        figure_files(f"{R}/figures/coverage_validity", category="Coverage", caption="../report/coverage.rst"),
    log:
        f"{R}/logs/figures/coverage_validity.log",
    benchmark:
        f"{R}/benchmarks/figures/coverage_validity.tsv"
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        code=library_code("hjcp.pipeline.report_jobs:validity_figure_job"),
    script:
        "../scripts/fig_validity.py"
