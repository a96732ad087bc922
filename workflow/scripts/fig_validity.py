from hjcp.pipeline.jobs import job, stem
from hjcp.pipeline.report_jobs import validity_figure_job

with job(snakemake):
    validity_figure_job(snakemake.input[0], stem(snakemake.output[0]))
