# The coverage audit (hjcp.evaluate.coverage): how often the bound that released pi_nom held, on fresh
# calibration-like states (a) and at deployment (b), for members and the full ensemble per mode.


rule joint_residuals:
    """An ensemble's residuals at its own q = 0 switching states: the joint mode's calibration set, and fresh
    states for the ensemble's coverage (a)."""
    input:
        unpack(inputs("joint_residuals")),
    output:
        **outputs("joint_residuals", "subset"),
    log:
        L.log("calibration", "joint_{subset}"),
    benchmark:
        L.benchmark("calibration", "joint_{subset}")
    wildcard_constraints:
        **rule_patterns("joint_residuals"),
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        seeds=lambda wildcards: PLAN.subset_seeds(wildcards.subset),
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
        unpack(inputs("coverage_audit")),
    output:
        **outputs("coverage_audit"),
    log:
        L.log("coverage", "audit"),
    benchmark:
        L.benchmark("coverage", "audit")
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        seeds=PLAN.seeds,
        strategies=PLAN.table_strategies,
        modes=PLAN.eval_modes,
        paper_rows=True,
        rollout_alphas=[float(a) for a in PLAN.rollout_alphas],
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
        unpack(inputs("coverage_summary")),
    output:
        summary=report(outputs("coverage_summary")["summary"], category="Coverage", caption="../report/coverage.rst"),
    log:
        L.log("coverage", "summary"),
    benchmark:
        L.benchmark("coverage", "summary")
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        alpha=float(PLAN.table_alpha),
        code=library_code("hjcp.pipeline.report_jobs:coverage_summary_job"),
    script:
        "../scripts/coverage_summary.py"


rule coverage_validity:
    """The validity figure: coverage against 1 - alpha, the diagonal drawn."""
    input:
        unpack(inputs("coverage_validity")),
    output:
        figure=reported_figure(outputs("coverage_validity")["figure"], "coverage_validity"),
    log:
        L.log("figures", "coverage_validity"),
    benchmark:
        L.benchmark("figures", "coverage_validity")
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        code=library_code("hjcp.pipeline.report_jobs:validity_figure_job"),
    script:
        "../scripts/fig_validity.py"
