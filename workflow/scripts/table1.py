from hjcp.pipeline.jobs import stem, job
from hjcp.pipeline.report_jobs import table1_job

with job(snakemake):
    p = snakemake.params
    table1_job(snakemake.input.cells, snakemake.input.quantiles, stem(snakemake.output.table[0]), seeds=p.seeds, alpha=p.alpha, configurations=p.configurations,
               trials=p.trials, paper=p.paper, mode_quantiles=snakemake.input.mode_quantiles)
