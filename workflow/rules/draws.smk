# Conclusions across draws of members (hjcp.evaluate.draws): random ensembles from a pool of members, each in
# every mode and strategy at tables.alpha, against its own best member. Not part of `all` (it trains the pool's
# extra members): `snakemake -c2 draws`.


rule draw_cells:
    """One job's draws: Algorithm 2 in every mode and strategy on the evaluation trials, per-trial outcomes kept."""
    input:
        unpack(inputs("draw_cells")),
    output:
        **outputs("draw_cells", "index"),
    log:
        L.log("draws", "job{index}"),
    benchmark:
        L.benchmark("draws", "job{index}")
    wildcard_constraints:
        **rule_patterns("draw_cells"),
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        seeds=lambda wildcards: PLAN.draw_job_seeds(wildcards.index),
        draws=lambda wildcards: PLAN.draws_of_job(wildcards.index),
        alpha=float(PLAN.table_alpha),
        trials=PLAN.trials,
        evaluation_seed=config["evaluation"]["seed"],
        strategies=PLAN.table_strategies,
        modes=PLAN.draw_modes,
        n_joint=config["subsets"]["n_joint"],
        closed_loop=CLOSED_LOOP,
        horizon=config["calibration"]["horizon"],
        n_cal=config["calibration"]["n_cal"],
        env=ENV,
        device=DEVICE,
        code=library_code("hjcp.pipeline.ensemble_jobs:draw_cells_job"),
    script:
        "../scripts/draw_cells.py"


rule draws_table:
    """Every draw against its best member, the summary over draws and its figure."""
    input:
        unpack(inputs("draws_table")),
    output:
        **outputs("draws_table"),
    log:
        L.log("tables", "draws"),
    benchmark:
        L.benchmark("tables", "draws")
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        pool=PLAN.draw_pool,
        max_violation=config["quality"]["max_violation"],
        margins=config["subsets"]["margins"],
        seed=config["draws"]["seed"],
        trials=PLAN.trials,
        code=library_code("hjcp.pipeline.report_jobs:draws_table_job"),
    script:
        "../scripts/draws_table.py"


rule draws:
    """The draws target: `snakemake -c2 draws`."""
    input:
        unpack(inputs("draws")),
