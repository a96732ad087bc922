from hjcp.pipeline.jobs import coverage_audit_job, job

with job(snakemake, uses_torch=True):
    i, p = snakemake.input, snakemake.params
    coverage_audit_job(i.members, i.calibrations, i.fresh, i.joint, p.deployed, p.outs, seeds=p.seeds,
                       strategies=p.strategies, modes=p.modes, n_cal=p.n_cal, env=p.env, device=p.device,
                       declared=[*i, *snakemake.output])
