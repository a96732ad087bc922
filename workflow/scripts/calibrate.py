from hjcp.pipeline.jobs import calibrate_job, job

with job(snakemake, uses_torch=True):
    p = snakemake.params
    calibrate_job(snakemake.input.member[0], snakemake.output.calibration, seed=int(snakemake.wildcards.seed),
                  n_cal=p.n_cal, horizon=p.horizon, env=p.env, device=p.device, fresh_csv=snakemake.output.fresh,
                  n_fresh=p.n_fresh)
