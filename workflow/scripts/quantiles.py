from hjcp.pipeline.jobs import job, quantiles_job

with job(snakemake):
    quantiles_job(snakemake.input.quantiles, snakemake.output.quantiles, seed=int(snakemake.wildcards.seed))
