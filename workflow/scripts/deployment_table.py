from hjcp.pipeline.jobs import job, stem
from hjcp.pipeline.report_jobs import deployment_table_job

with job(snakemake):
    i, p = snakemake.input, snakemake.params
    deployment_table_job(i.cells, i.coverage, stem(snakemake.output.table[0]), alpha=p.alpha, margins=p.margins,
                         trials=p.trials)
