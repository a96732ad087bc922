from hjcp.jobs import job, stem, subsets_table_job

with job(snakemake):
    i, p = snakemake.input, snakemake.params
    subsets_table_job(i.cells, i.members, i.selection, stem(snakemake.output[0]), stem(snakemake.output[3]),
                      max_violation=p.max_violation, trials=p.trials)
