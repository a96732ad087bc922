from hjcp.pipeline.ensemble_jobs import adaptive_job
from hjcp.pipeline.jobs import job

with job(snakemake, uses_torch=True):
    i, p = snakemake.input, snakemake.params
    adaptive_job(i.members, i.calibrations, i.quantiles, i.tested, i.joint[0] if i.joint else None,
                 snakemake.output.trials,
                 seeds=p.seeds, alpha=p.alpha, settings=p.settings, shift_name=snakemake.wildcards.shift,
                 shift=p.shift, n_cal=p.n_cal, horizon=p.horizon, env=p.env, device=p.device)
