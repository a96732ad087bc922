from hjcp.jobs import job, stem, validity_figure_job

with job(snakemake):
    validity_figure_job(snakemake.input[0], stem(snakemake.output[0]))
