from hjcp.jobs import alpha_curves_figure_job, job, stem

with job(snakemake):
    p = snakemake.params
    alpha_curves_figure_job(list(snakemake.input), stem(snakemake.output[0]), controllers=p.controllers,
                            titles=p.titles, max_violation=p.max_violation, trials=p.trials)
