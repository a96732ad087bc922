from hjcp.jobs import coverage_fresh_job, job

with job(snakemake):
    p = snakemake.params
    coverage_fresh_job(snakemake.input[0], snakemake.output[0], seed=int(snakemake.wildcards.seed),
                       n_fresh=p.n_fresh, env=p.env, device=p.device)
