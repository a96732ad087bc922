from hjcp.jobs import stem, job, robustness_figure_job

with job(snakemake):
    p = snakemake.params
    robustness_figure_job(list(snakemake.input), stem(snakemake.output[0]), controllers=p.controllers, titles=p.titles,
                          trials=p.trials)
