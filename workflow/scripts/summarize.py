from hjcp.pipeline.jobs import job, summary_job

with job(snakemake):
    summary_job(snakemake.input.cells, snakemake.output.summary, trials=snakemake.params.trials)
