from hjcp.pipeline.ensemble_jobs import coverage_audit_job
from hjcp.pipeline.jobs import job

with job(snakemake, uses_torch=True):
    i, p = snakemake.input, snakemake.params
    coverage_audit_job(i.members, i.calibrations, i.fresh, i.joint[0], i.deployed, snakemake.output.audits,
                       seeds=p.seeds, strategies=p.strategies, modes=p.modes, n_cal=p.n_cal, env=p.env,
                       device=p.device, stored=i.stored, horizon=p.horizon, paper_rows=p.paper_rows,
                       rollout_alphas=p.rollout_alphas)
