from hjcp.pipeline.jobs import job, stem
from hjcp.pipeline.report_jobs import validity_figure_job

with job(snakemake):
    validity_figure_job(snakemake.input.summary[0], stem(snakemake.output.figure[0]))
