from hjcp.pipeline.jobs import job, risk_jobs

with job(snakemake, uses_torch=True):
    p = snakemake.params
    risk_jobs(p.plan, list(snakemake.output), inputs=list(snakemake.input), epsilon=p.epsilon, delta=p.delta,
              n_cert=p.n_cert, trials=p.trials, env=p.env, device=p.device)
