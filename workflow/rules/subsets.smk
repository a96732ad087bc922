# Every ensemble of two or more members (26 for five seeds) at tables.alpha, in every calibration mode and
# strategy, on the member cells' evaluation trials; set against each subset's mean and best member. In `all`
# unless subsets.all is false (hjcp.pipeline.plan.Plan.all_outputs).


rule subset_cells:
    """Algorithm 2 for every subset of one size whose highest seed is ``last``; the ensembles that the evaluate
    stage has at tables.alpha are read from its cells, not run again."""
    input:
        unpack(inputs("subset_cells")),
    output:
        **outputs("subset_cells", "size", "last"),
    log:
        L.log("subsets", "size{size}_last{last}"),
    benchmark:
        L.benchmark("subsets", "size{size}_last{last}")
    wildcard_constraints:
        **rule_patterns("subset_cells"),
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        seeds=lambda wildcards: PLAN.subset_job_seeds(wildcards.last),
        alpha=float(PLAN.table_alpha),
        trials=PLAN.trials,
        evaluation_seed=config["evaluation"]["seed"],
        strategies=PLAN.table_strategies,
        modes=PLAN.score_modes,
        n_joint=config["subsets"]["n_joint"],
        horizon=config["calibration"]["horizon"],
        n_cal=config["calibration"]["n_cal"],
        env=ENV,
        device=DEVICE,
        code=library_code("hjcp.pipeline.ensemble_jobs:subset_cells_job"),
    script:
        "../scripts/subset_cells.py"


rule subsets_table:
    """Every subset's ensemble against its members: the table and its figure."""
    input:
        unpack(inputs("subsets_table")),
    output:
        table=report(outputs("subsets_table")["table"], category="Tables", caption="../report/subsets.rst"),
        figure=reported_figure(outputs("subsets_table")["figure"], "subsets"),
    log:
        L.log("tables", "subsets"),
    benchmark:
        L.benchmark("tables", "subsets")
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        max_violation=config["quality"]["max_violation"],
        margins=config["subsets"]["margins"],
        trials=PLAN.trials,
        code=library_code("hjcp.pipeline.report_jobs:subsets_table_job"),
    script:
        "../scripts/subsets_table.py"
