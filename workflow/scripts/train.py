from hjcp.pipeline.jobs import job, train_job

with job(snakemake, uses_torch=True):
    p, out = snakemake.params, snakemake.output
    train_job(snakemake.wildcards.seed, p.train, snakemake.config, out.member, out.curve, threads=snakemake.threads,
              device=p.device, env=p.env, selection=p.selection)
