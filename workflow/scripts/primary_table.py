from hjcp.pipeline.jobs import job, stem
from hjcp.pipeline.report_jobs import primary_table_job

with job(snakemake):
    primary_table_job(snakemake.input.cells, snakemake.input.plan[0], stem(snakemake.output.table[0]))
