from hjcp.pipeline.jobs import job
from hjcp.report.page import results_page_job

with job(snakemake):
    p = snakemake.params
    results_page_job(snakemake.input.tables, snakemake.input.figures, snakemake.output.page, config=snakemake.config,
                     code=p.commit)
