from hjcp.pipeline.jobs import job, stem
from hjcp.pipeline.report_jobs import cell_figure_job

with job(snakemake):
    p = snakemake.params
    cell_figure_job(snakemake.input.cells, stem(snakemake.output.figure[0]), figure=snakemake.wildcards.figure,
                    args=p.args, trials=p.trials)
