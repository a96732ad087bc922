from hjcp.pipeline.jobs import job, stem
from hjcp.pipeline.report_jobs import coverage_summary_job

with job(snakemake):
    coverage_summary_job(snakemake.input.audits, stem(snakemake.output.summary[0]), alpha=snakemake.params.alpha)
