from hjcp.pipeline.jobs import job, stem
from hjcp.pipeline.report_jobs import draws_table_job

with job(snakemake):
    i, o, p = snakemake.input, snakemake.output, snakemake.params
    draws_table_job(i.cells, i.members, i.selection, o.draws, stem(o.table[0]), stem(o.figure[0]), pool=p.pool,
                    max_violation=p.max_violation, margins=p.margins, seed=p.seed, trials=p.trials)
