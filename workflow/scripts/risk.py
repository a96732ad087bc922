from hjcp.jobs import job, risk_job

with job(snakemake):
    i, p, wc = snakemake.input, snakemake.params, snakemake.wildcards
    risk_job(wc.controller, i.members, i.calibrations, i.joint[0] if i.joint else None, snakemake.output[0],
             alphas=p.alphas, epsilon=p.epsilon, delta=p.delta, selection_trials=p.selection_trials,
             n_cert=p.n_cert, n_cal=p.n_cal, env=p.env, device=p.device)
