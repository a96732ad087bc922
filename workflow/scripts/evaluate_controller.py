from hjcp.jobs import evaluate_controller_job, job

with job(snakemake):
    p, out = snakemake.params, snakemake.output
    evaluate_controller_job(snakemake.wildcards.controller, snakemake.input.members, snakemake.input.quantiles,
                            list(out.cells), alphas=p.alphas, trials=p.trials, seed=p.seed, env=p.env,
                            device=p.device, deployed_outs=list(out.deployed))
