from hjcp.jobs import coverage_summary_job, job, stem

with job(snakemake):
    coverage_summary_job(list(snakemake.input), stem(snakemake.output[0]), alpha=snakemake.params.alpha)
