from hjcp.pipeline.jobs import job, summary_job

with job(snakemake):
    summary_job(list(snakemake.input), snakemake.output[0], trials=snakemake.params.trials)
