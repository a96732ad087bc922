from hjcp.pipeline.jobs import stem, job
from hjcp.pipeline.report_jobs import environment_figure_job

with job(snakemake, uses_torch=True):
    p = snakemake.params
    environment_figure_job(snakemake.input.members, snakemake.input.quantiles, stem(snakemake.output.figure[0]), seeds=p.seeds,
                           alpha=p.alpha, strategy=p.strategy, env=p.env, figure_seed=p.figure_seed,
                           device=p.device)
