from hjcp.jobs import job, risk_jobs

with job(snakemake):
    i, p = snakemake.input, snakemake.params
    risk_jobs(p.plan, list(snakemake.output), inputs=list(i), alphas=p.alphas, epsilon=p.epsilon, delta=p.delta,
              n_cert=p.n_cert, trials=p.trials, env=p.env, device=p.device)
