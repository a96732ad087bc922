from hjcp.pipeline.jobs import job, stem
from hjcp.pipeline.report_jobs import subsets_table_job

with job(snakemake):
    i, p = snakemake.input, snakemake.params
    subsets_table_job(i.cells, i.members, i.selection, stem(snakemake.output.table[0]), stem(snakemake.output.figure[0]),
                      max_violation=p.max_violation, margins=p.margins, trials=p.trials)
