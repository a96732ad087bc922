rule table1:
    """The paper's Table 1 at tables.alpha."""
    input:
        cells=table1_cells,
        quantiles=[quantile_file(s, TABLE_ALPHA) for s in SEEDS],
    output:
        report(
            multiext(f"{R}/tables/table1", *(f".{e}" for e in TABLE_EXTS)),
            category="Tables",
            caption="../report/table1.rst",
        ),
    log:
        f"{R}/logs/tables/table1.log",
    benchmark:
        f"{R}/benchmarks/tables/table1.tsv"
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        seeds=SEEDS,
        alpha=float(TABLE_ALPHA),
        trials=TRIALS,
        paper=PAPER_SYSTEM,
        configurations=CONFIGURATIONS,
        code=library_code("hjcp.pipeline.report_jobs:table1_job"),
    script:
        "../scripts/table1.py"


rule table2:
    """The paper's Table 2 at tables.alpha, each group's best member chosen on the selection stream."""
    input:
        cells=table2_cells,
        selection=table2_selection_cells,
    output:
        report(
            multiext(f"{R}/tables/table2", *(f".{e}" for e in TABLE_EXTS)),
            category="Tables",
            caption="../report/table2.rst",
        ),
    log:
        f"{R}/logs/tables/table2.log",
    benchmark:
        f"{R}/benchmarks/tables/table2.tsv"
    conda:
        "../envs/hjcp.yaml"
    threads: 1
    params:
        subsets=SUBSETS,
        alpha=float(TABLE_ALPHA),
        max_violation=config["quality"]["max_violation"],
        trials=TRIALS,
        paper=PAPER_SYSTEM,
        configurations=TABLE_STRATEGIES,  # the paper's mode; every mode per subset: the subsets table
        code=library_code("hjcp.pipeline.report_jobs:table2_job"),
    script:
        "../scripts/table2.py"
