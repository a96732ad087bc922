from hjcp.pipeline.jobs import job, quantile_job

with job(snakemake):
    quantile_job(snakemake.input.calibration[0], snakemake.output.quantile, seed=int(snakemake.wildcards.seed),
                 alpha=snakemake.params.alpha,
                 n_cal=snakemake.params.n_cal)
