from hjcp.pipeline.jobs import job, risk_jobs

with job(snakemake, uses_torch=True):
    p = snakemake.params
    i = snakemake.input
    risk_jobs(i.members, i.quantiles, i.cells, snakemake.output.risks, epsilon=p.epsilon, delta=p.delta,
              n_cert=p.n_cert, trials=p.trials, rollout_alphas=p.rollout_alphas, env=p.env,
              device=p.device)
