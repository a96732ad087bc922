from hjcp.jobs import stem, job, strategies_figure_job

with job(snakemake):
    p = snakemake.params
    strategies_figure_job(list(snakemake.input), stem(snakemake.output[0]), controllers=p.controllers,
                          trials=p.trials)
