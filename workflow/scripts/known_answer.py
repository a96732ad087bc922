from hjcp.pipeline.jobs import job, known_answer_job, stem

with job(snakemake, uses_torch=True):
    i, p = snakemake.input, snakemake.params
    known_answer_job(i.members, i.quantiles, i.cells, i.nominal, stem(snakemake.output[0]), stem(snakemake.output[2]),
                     seeds=p.seeds, alpha=p.alpha, n_cal=p.n_cal, horizon=p.horizon, trials=p.trials,
                     evaluation_seed=p.evaluation_seed, env=p.env, device=p.device)
