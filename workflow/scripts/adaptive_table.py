from hjcp.pipeline.jobs import job, stem
from hjcp.pipeline.report_jobs import adaptive_table_job

with job(snakemake):
    i, o, p = snakemake.input, snakemake.output, snakemake.params
    adaptive_table_job(i.trials, stem(o.table[0]), stem(o.figure[0]), alpha=p.alpha, step=p.step, batch=p.batch,
                       margins=p.margins, trials=p.trials)
