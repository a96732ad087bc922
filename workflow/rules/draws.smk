# Conclusions across draws of members (hjcp.evaluate.draws): random ensembles from a pool of members, each in
# every mode and strategy at tables.alpha, against its own best member. Not part of `all` (it trains the pool's
# extra members): `snakemake -c2 draws`.


rule draw_cells:
    """One job's draws: Algorithm 2 in every mode and strategy on the evaluation trials, per-trial outcomes kept."""
    input:
        members=lambda wc: [member_file(s) for s in draw_job_seeds(wc)],
        calibrations=lambda wc: [f"{R}/calibration/seed{s}.csv" for s in draw_job_seeds(wc)],
    output:
        f"{R}/draws/job{{index}}.csv",
    log:
        f"{R}/logs/draws/job{{index}}.log",
    benchmark:
        f"{R}/benchmarks/draws/job{{index}}.tsv"
    wildcard_constraints:
        index=r"\d+",
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        seeds=draw_job_seeds,
        draws=lambda wc: [list(d) for d in DRAW_JOBS[int(wc.index)]],
        alpha=float(TABLE_ALPHA),
        trials=TRIALS,
        evaluation_seed=config["evaluation"]["seed"],
        strategies=TABLE_STRATEGIES,
        modes=in_mode_order(config["draws"]["modes"]),
        n_joint=config["subsets"]["n_joint"],
        closed_loop=config["deployment"],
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
        cells=[f"{R}/draws/job{i}.csv" for i in range(len(DRAW_JOBS))],
        members=[cell_file(f"member{s}", TABLE_ALPHA) for s in DRAW_POOL],
        selection=[f"{R}/eval/selection/member{s}/alpha{TABLE_ALPHA}.csv" for s in DRAW_POOL],
    output:
        draws=f"{R}/draws/draws.csv",
        table=multiext(f"{R}/tables/draws", ".csv", ".md"),
        figure=multiext(f"{R}/figures/draws", ".pdf", ".png"),
    log:
        f"{R}/logs/tables/draws.log",
    benchmark:
        f"{R}/benchmarks/tables/draws.tsv"
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        pool=DRAW_POOL,
        max_violation=config["quality"]["max_violation"],
        margins=config["subsets"]["margins"],
        seed=config["draws"]["seed"],
        trials=TRIALS,
        code=library_code("hjcp.pipeline.report_jobs:draws_table_job"),
    script:
        "../scripts/draws_table.py"


rule draws:
    """The draws target: `snakemake -c2 draws`."""
    input:
        rules.draws_table.output,
