from hjcp.pipeline.jobs import job
from hjcp.pipeline.report_jobs import primary_plan_job

with job(snakemake):
    p = snakemake.params
    primary_plan_job(snakemake.input.cells, snakemake.input.selection, snakemake.output.plan,
                     configurations=p.configurations, ensembles=p.ensembles, settings=p.settings,
                     max_violation=p.max_violation, trials=p.trials)
