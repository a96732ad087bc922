# The adaptive target (`snakemake -c2 adaptive`; not in `all`, for its time): the adaptive mode
# (hjcp.safety.adaptive), whose threshold moves between batches of trials by the bound's errors observed at
# release states, beside the paper's mode, the joint mode and closed_loop_tested on the same trials at
# tables.alpha, for every member and the full ensemble, at the training distribution and under each shift of
# adaptive.shifts.


rule adaptive_run:
    """One distribution's sequences: every member and the full ensemble, adaptive and fixed, on the same trials."""
    input:
        unpack(inputs("adaptive_run")),
    output:
        **outputs("adaptive_run", "shift"),
    log:
        L.log("adaptive", "{shift}"),
    benchmark:
        L.benchmark("adaptive", "{shift}")
    wildcard_constraints:
        **rule_patterns("adaptive_run"),
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        seeds=PLAN.seeds,
        alpha=float(PLAN.table_alpha),
        settings=tracked("adaptive", {k: v for k, v in config["adaptive"].items() if k != "shifts"}),
        shift=lambda wildcards: PLAN.adaptive_shift(wildcards.shift),
        n_cal=config["calibration"]["n_cal"],
        horizon=config["calibration"]["horizon"],
        env=ENV,
        device=DEVICE,
        code=library_code("hjcp.pipeline.ensemble_jobs:adaptive_job"),
    script:
        "../scripts/adaptive_run.py"


rule adaptive_table:
    """Every distribution's sequences in one table, with paired differences, and the running-miscoverage figure."""
    input:
        unpack(inputs("adaptive_table")),
    output:
        table=report(outputs("adaptive_table")["table"], category="Tables", caption="../report/adaptive.rst"),
        figure=reported_figure(outputs("adaptive_table")["figure"], "adaptive"),
    log:
        L.log("tables", "adaptive"),
    benchmark:
        L.benchmark("tables", "adaptive")
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        alpha=float(PLAN.table_alpha),
        step=config["adaptive"]["step"],
        batch=config["adaptive"]["batch"],
        trials=config["adaptive"]["trials"],
        margins=config["subsets"]["margins"],
        code=library_code("hjcp.pipeline.report_jobs:adaptive_table_job"),
    script:
        "../scripts/adaptive_table.py"


rule adaptive:
    """The adaptive target: `snakemake -c2 adaptive`."""
    input:
        unpack(inputs("adaptive")),
