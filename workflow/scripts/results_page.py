from hjcp.pipeline.jobs import job
from hjcp.report.page import results_page_job

with job(snakemake):
    i = snakemake.input
    results_page_job(i.tables, i.figures, snakemake.output.page, config=snakemake.config, code=snakemake.params.commit,
                     reports=i.reports, markdown=i.markdown)
