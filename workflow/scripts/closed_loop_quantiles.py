from hjcp.pipeline.ensemble_jobs import closed_loop_job
from hjcp.pipeline.jobs import job

with job(snakemake, uses_torch=True):
    i, p = snakemake.input, snakemake.params
    closed_loop_job(i.members, i.calibrations, (i.joint or [None])[0], snakemake.output.quantiles, seeds=p.seeds, mode=snakemake.wildcards.mode,
                    settings=p.settings, horizon=p.horizon, n_cal=p.n_cal, env=p.env, device=p.device)
