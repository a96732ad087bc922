from hjcp.jobs import evaluate_controller_job, job

with job(snakemake):
    p = snakemake.params
    evaluate_controller_job(snakemake.wildcards.controller, snakemake.input.members, snakemake.input.quantiles,
                            list(snakemake.output), alphas=p.alphas, trials=p.trials, seed=p.seed, env=p.env,
                            device=p.device)
