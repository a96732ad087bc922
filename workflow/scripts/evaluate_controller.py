from hjcp.pipeline.jobs import evaluate_controller_job, job

with job(snakemake, uses_torch=True):
    p = snakemake.params
    i, o = snakemake.input, snakemake.output
    evaluate_controller_job(snakemake.wildcards.controller, i.members, i.quantiles, o.cells, trials=p.trials,
                            seed=p.seed, env=p.env, device=p.device, deployed=o.deployed)
