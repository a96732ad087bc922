from hjcp.jobs import stem, certificate_figure_job, job

with job(snakemake):
    certificate_figure_job(snakemake.input[0], stem(snakemake.output[0]), policy=snakemake.params.policy,
                           n_cert=snakemake.params.n_cert)
