rule table1:
    """The paper's Table 1 at tables.alpha."""
    input:
        unpack(inputs("table1")),
    output:
        table=report(outputs("table1")["table"], category="Tables", caption="../report/table1.rst"),
    log:
        L.log("tables", "table1"),
    benchmark:
        L.benchmark("tables", "table1")
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        seeds=PLAN.seeds,
        alpha=float(PLAN.table_alpha),
        trials=PLAN.trials,
        paper=PLAN.paper_system,
        configurations=PLAN.configurations,
        code=library_code("hjcp.pipeline.report_jobs:table1_job"),
    script:
        "../scripts/table1.py"


rule table2:
    """The paper's Table 2 at tables.alpha, each group's best member chosen on the selection stream."""
    input:
        unpack(inputs("table2")),
    output:
        table=report(outputs("table2")["table"], category="Tables", caption="../report/table2.rst"),
    log:
        L.log("tables", "table2"),
    benchmark:
        L.benchmark("tables", "table2")
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        subsets=PLAN.subsets,
        alpha=float(PLAN.table_alpha),
        max_violation=config["quality"]["max_violation"],
        trials=PLAN.trials,
        paper=PLAN.paper_system,
        configurations=PLAN.table_strategies,  # the paper's mode; every mode per subset: the subsets table
        code=library_code("hjcp.pipeline.report_jobs:table2_job"),
    script:
        "../scripts/table2.py"
