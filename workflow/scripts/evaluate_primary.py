from hjcp.pipeline.jobs import evaluate_primary_job, job

with job(snakemake, uses_torch=True):
    p = snakemake.params
    evaluate_primary_job(snakemake.wildcards.controller, snakemake.input.members, snakemake.input.quantiles,
                         snakemake.input.plan[0], snakemake.output.cell, alpha=p.alpha, env=p.env, device=p.device)
