from hjcp.pipeline.jobs import job, joint_residuals_job

with job(snakemake, uses_torch=True):
    p = snakemake.params
    joint_residuals_job(snakemake.input.members, snakemake.output.residuals, seeds=p.seeds, n_cal=p.n_cal,
                        n_fresh=p.n_fresh, env=p.env, device=p.device, horizon=p.horizon)
