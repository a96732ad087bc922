from hjcp.pipeline.jobs import evaluate_controller_job, job

with job(snakemake, uses_torch=True):
    p = snakemake.params
    evaluate_controller_job(snakemake.wildcards.controller, snakemake.input.members, p.quantiles, p.cells,
                            trials=p.trials, seed=p.seed, env=p.env, device=p.device, deployed=p.deployed,
                            declared=[*snakemake.input, *snakemake.output])
