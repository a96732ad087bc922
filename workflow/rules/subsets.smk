# Every ensemble of two or more members (26 for five seeds) at tables.alpha, in every calibration mode and
# strategy, on the member cells' evaluation trials; set against each subset's mean and best member.

if SUBSET_JOBS:
    STAGE_OUTPUTS += [f"{R}/tables/subsets.{ext}" for ext in ("csv", "md")] + [
        f"{R}/figures/subsets.{ext}" for ext in ("pdf", "png")
    ]


rule subset_cells:
    """Algorithm 2 for every subset of one size whose highest seed is ``last``; the ensembles that the evaluate
    stage has at tables.alpha are read from its cells, not run again."""
    input:
        members=lambda wc: [member_file(s) for s in subset_job_seeds(wc)],
        calibrations=lambda wc: [f"{R}/calibration/seed{s}.csv" for s in subset_job_seeds(wc)],
        joint=lambda wc: list(subset_job_joints(wc).values()),
        cells=lambda wc: list(subset_job_cells(wc).values()),
    output:
        subset_job_file("{size}", "{last}"),
    log:
        f"{R}/logs/subsets/size{{size}}_last{{last}}.log",
    benchmark:
        f"{R}/benchmarks/subsets/size{{size}}_last{{last}}.tsv"
    wildcard_constraints:
        size=r"\d+",
        last=r"\d+",
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        seeds=subset_job_seeds,
        alpha=float(TABLE_ALPHA),
        trials=TRIALS,
        evaluation_seed=config["evaluation"]["seed"],
        strategies=TABLE_STRATEGIES,
        modes=SCORE_MODES,
        n_joint=config["subsets"]["n_joint"],
        joint_csvs=subset_job_joints,
        cells=subset_job_cells,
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
        cells=[subset_job_file(n, last) for n, last in SUBSET_JOBS],
        members=[cell_file(f"member{s}", TABLE_ALPHA) for s in SEEDS],
        selection=[f"{R}/eval/selection/member{s}/alpha{TABLE_ALPHA}.csv" for s in SEEDS],
    output:
        report(multiext(f"{R}/tables/subsets", ".csv", ".md"), category="Tables", caption="../report/subsets.rst"),
        figure_files(f"{R}/figures/subsets", category="Figures", caption="../report/subsets.rst"),
    log:
        f"{R}/logs/tables/subsets.log",
    benchmark:
        f"{R}/benchmarks/tables/subsets.tsv"
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        max_violation=config["quality"]["max_violation"],
        margins=config["subsets"]["margins"],
        trials=TRIALS,
        code=library_code("hjcp.pipeline.report_jobs:subsets_table_job"),
    script:
        "../scripts/subsets_table.py"
