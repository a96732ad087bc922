from hjcp.jobs import job, risk_job

with job(snakemake):
    i, p, wc = snakemake.input, snakemake.params, snakemake.wildcards
    risk_job(wc.controller, i.members, i.quantiles, i.cells, snakemake.output[0], alphas=p.alphas,
             epsilon=p.epsilon, delta=p.delta, n_cert=p.n_cert, trials=p.trials, env=p.env, device=p.device)
