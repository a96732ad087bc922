from hjcp.pipeline.jobs import ensemble_quantiles_job, job

with job(snakemake):
    p = snakemake.params
    ensemble_quantiles_job(snakemake.input.calibrations, (snakemake.input.joint or [None])[0], snakemake.output.quantile,
                           seeds=p.seeds, mode=snakemake.wildcards.mode, alpha=float(snakemake.wildcards.alpha), n_cal=p.n_cal)
