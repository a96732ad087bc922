from hjcp.pipeline.jobs import stem, job
from hjcp.pipeline.report_jobs import certificate_figure_job

with job(snakemake):
    certificate_figure_job(snakemake.input.certificate[0], stem(snakemake.output.figure[0]), policy=snakemake.params.policy,
                           n_cert=snakemake.params.n_cert)
