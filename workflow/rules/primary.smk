# The primary comparison (hjcp.evaluate.primary): the full ensemble in each configuration of primary.configurations
# against its best member, on a fresh paired stream whose size its plan sets from a power calculation.


rule primary_plan:
    """The family's best member, the discordances measured on the evaluation trials, and the stream's size."""
    input:
        unpack(inputs("primary_plan")),
    output:
        **outputs("primary_plan"),
    log:
        L.log("primary", "plan"),
    benchmark:
        L.benchmark("primary", "plan")
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        configurations=PLAN.primary_configurations,
        ensembles=PLAN.primary_ensembles,
        settings=tracked(
            "primary", {**config["primary"], "margins": dict(sorted(config["primary"]["margins"].items()))}
        ),
        max_violation=config["quality"]["max_violation"],
        trials=PLAN.trials,
        code=library_code("hjcp.pipeline.report_jobs:primary_plan_job"),
    script:
        "../scripts/primary_plan.py"


rule evaluate_primary:
    """One controller of the family (the full ensemble in one configuration, or a member: the best is chosen
    from the data) on the primary stream, as many trials as the plan says."""
    input:
        unpack(inputs("evaluate_primary")),
    output:
        **outputs("evaluate_primary", "controller"),
    log:
        L.log("primary", "{controller}"),
    benchmark:
        L.benchmark("primary", "{controller}")
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        alpha=float(PLAN.table_alpha),
        env=ENV,
        device=DEVICE,
        code=library_code("hjcp.pipeline.jobs:evaluate_primary_job"),
    script:
        "../scripts/evaluate_primary.py"


rule primary_table:
    """The family's table: each contrast's differences with one-sided bounds, p, Holm-adjusted p, power,
    agreement p and verdict."""
    input:
        unpack(inputs("primary_table")),
    output:
        table=report(outputs("primary_table")["table"], category="Tables", caption="../report/primary.rst"),
    log:
        L.log("tables", "primary"),
    benchmark:
        L.benchmark("tables", "primary")
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        code=library_code("hjcp.pipeline.report_jobs:primary_table_job"),
    script:
        "../scripts/primary_table.py"
