from hjcp.pipeline.jobs import stem, job
from hjcp.pipeline.report_jobs import value_slice_job

with job(snakemake, uses_torch=True):
    p = snakemake.params
    value_slice_job(snakemake.input.members, snakemake.input.quantiles, stem(snakemake.output.figure[0]), seeds=p.seeds,
                    alpha=p.alpha, env=p.env, figure_seed=p.figure_seed, device=p.device, horizon=p.horizon)
