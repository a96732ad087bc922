from hjcp.pipeline.jobs import stem, job
from hjcp.pipeline.report_jobs import member_figures_job

with job(snakemake):
    i, o = snakemake.input, snakemake.output
    member_figures_job(i.member[0], i.history[0], i.calibration[0], i.quantiles[0], stem(o.training[0]), stem(o.scores[0]),
                       seed=int(snakemake.wildcards.seed))
