from hjcp.jobs import stem, job, table1_job

with job(snakemake):
    p = snakemake.params
    table1_job(snakemake.input.cells, snakemake.input.quantiles, stem(snakemake.output[0]), seeds=p.seeds, alpha=p.alpha, strategies=p.strategies,
               trials=p.trials, paper=p.paper)
