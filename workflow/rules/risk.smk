# Risk-controlled alpha (hjcp.evaluate.risk): Learn then Test picks alpha for a trial-level violation target on the
# evaluation cells (trials independent of the calibration and of the certificate's), and Phase 2 certifies that
# filter on a fresh stream; for every member, and the full ensemble under every configured strategy and
# calibration mode.


rule risk:
    """Every policy's risk-controlled alpha and its certificate, one file each. One job: each policy's part
    takes a few seconds, about as long as a job's start."""
    input:
        unpack(inputs("risk")),
    output:
        **outputs("risk"),
    log:
        L.log("risk", "risk"),
    benchmark:
        L.benchmark("risk", "risk")
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        epsilon=config["risk"]["epsilon"],
        delta=config["risk"]["delta"],
        n_cert=config["risk"]["n_cert"],
        trials=PLAN.trials,
        rollout_alphas=[float(a) for a in PLAN.rollout_alphas],
        env=ENV,
        device=DEVICE,
        code=library_code("hjcp.pipeline.jobs:risk_jobs"),
    script:
        "../scripts/risk.py"


rule risk_table:
    """Every policy's risk-controlled alpha in one table."""
    input:
        unpack(inputs("risk_table")),
    output:
        table=report(outputs("risk_table")["table"], category="Tables", caption="../report/risk.rst"),
    log:
        L.log("tables", "risk"),
    benchmark:
        L.benchmark("tables", "risk")
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        code=library_code("hjcp.pipeline.report_jobs:risk_table_job"),
    script:
        "../scripts/risk_table.py"
