from hjcp.pipeline.jobs import job, known_answer_job, stem

with job(snakemake, uses_torch=True):
    i, p = snakemake.input, snakemake.params
    o = snakemake.output
    known_answer_job(i.members, i.quantiles, i.cells, i.nominal[0], stem(o.summary[0]), stem(o.figure[0]),
                     seeds=p.seeds, alpha=p.alpha, n_cal=p.n_cal, horizon=p.horizon, trials=p.trials,
                     evaluation_seed=p.evaluation_seed, env=p.env, device=p.device)
