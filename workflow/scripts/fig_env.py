from hjcp.jobs import stem, environment_figure_job, job

with job(snakemake):
    p = snakemake.params
    environment_figure_job(snakemake.input.members, snakemake.input.quantiles, stem(snakemake.output[0]), seeds=p.seeds,
                           alpha=p.alpha, strategy=p.strategy, env=p.env, figure_seed=p.figure_seed,
                           device=p.device)
