from hjcp.pipeline.jobs import job, stem
from hjcp.pipeline.report_jobs import risk_table_job

with job(snakemake):
    risk_table_job(snakemake.input.risks, stem(snakemake.output.table[0]))
