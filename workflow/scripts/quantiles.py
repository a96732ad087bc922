from hjcp.pipeline.jobs import job, quantiles_job

with job(snakemake):
    quantiles_job(list(snakemake.input), snakemake.output[0], seed=int(snakemake.wildcards.seed))
