# Risk-controlled alpha (hjcp.evaluate.risk): Learn then Test picks alpha for a trial-level violation target on the
# evaluation cells (trials independent of the calibration and of the certificate's), and Phase 2 certifies that
# filter on a fresh stream; for every member, and the full ensemble under every configured strategy and
# calibration mode.

STAGE_OUTPUTS += [f"{R}/tables/risk.{ext}" for ext in ("csv", "md")]


rule risk:
    """Every policy's risk-controlled alpha and its certificate, one file each. One job: each policy's part
    takes a few seconds, about as long as a job's start."""
    input:
        unpack(risk_inputs),
    output:
        [f"{R}/risk/{policy}.csv" for policy in RISK_POLICIES],
    log:
        f"{R}/logs/risk/risk.log",
    benchmark:
        f"{R}/benchmarks/risk/risk.tsv"
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        plan=risk_plan,
        epsilon=config["risk"]["epsilon"],
        delta=config["risk"]["delta"],
        n_cert=config["risk"]["n_cert"],
        trials=TRIALS,
        env=ENV,
        device=DEVICE,
        code=library_code("hjcp.pipeline.jobs:risk_jobs"),
    script:
        "../scripts/risk.py"


rule risk_table:
    """Every policy's risk-controlled alpha in one table."""
    input:
        [f"{R}/risk/{policy}.csv" for policy in RISK_POLICIES],
    output:
        report(multiext(f"{R}/tables/risk", ".csv", ".md"), category="Tables", caption="../report/risk.rst"),
    log:
        f"{R}/logs/tables/risk.log",
    benchmark:
        f"{R}/benchmarks/tables/risk.tsv"
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        code=library_code("hjcp.pipeline.report_jobs:risk_table_job"),
    script:
        "../scripts/risk_table.py"
