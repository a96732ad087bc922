from hjcp.jobs import coverage_audit_job, job

with job(snakemake):
    i, p = snakemake.input, snakemake.params
    coverage_audit_job(i.members, i.calibrations, i.fresh, i.joint, list(i.deployed), list(snakemake.output),
                       seeds=p.seeds, alphas=p.alphas, strategies=p.strategies, modes=p.modes, n_cal=p.n_cal,
                       env=p.env, device=p.device)
