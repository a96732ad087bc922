from hjcp.jobs import stem, job, table2_job

with job(snakemake):
    p = snakemake.params
    table2_job(list(snakemake.input), stem(snakemake.output[0]), subsets=p.subsets, alpha=p.alpha,
               trials=p.trials)
