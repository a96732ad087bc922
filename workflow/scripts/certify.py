from hjcp.pipeline.jobs import certify_job, job

with job(snakemake, uses_torch=True):
    wc, p = snakemake.wildcards, snakemake.params
    certify_job(wc.controller, snakemake.input.members, snakemake.input.quantiles, snakemake.output.certificate,
                alpha=float(wc.alpha), n_cert=p.n_cert, delta=p.delta, seed=p.seed, env=p.env, device=p.device)
