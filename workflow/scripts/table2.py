from hjcp.pipeline.jobs import stem, job
from hjcp.pipeline.report_jobs import table2_job

with job(snakemake):
    p = snakemake.params
    table2_job(snakemake.input.cells, snakemake.input.selection, stem(snakemake.output.table[0]), subsets=p.subsets,
               alpha=p.alpha, configurations=p.configurations, max_violation=p.max_violation, trials=p.trials, paper=p.paper)
