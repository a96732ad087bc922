from hjcp.pipeline.jobs import job, stem
from hjcp.pipeline.report_jobs import cell_figure_job

with job(snakemake):
    p = snakemake.params
    cell_figure_job(list(snakemake.input), stem(snakemake.output[0]), draw=p.draw, args=p.args, trials=p.trials)
