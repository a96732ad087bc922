from hjcp.jobs import coverage_audit_job, job

with job(snakemake):
    i, p = snakemake.input, snakemake.params
    coverage_audit_job(i.members, i.calibrations, i.fresh, i.joint, list(i.deployed), snakemake.output[0],
                       seeds=p.seeds, alpha=float(snakemake.wildcards.alpha), strategies=p.strategies,
                       modes=p.modes, n_cal=p.n_cal, env=p.env, device=p.device)
