from hjcp.pipeline.jobs import certify_summary_job, job

with job(snakemake):
    certify_summary_job(list(snakemake.input), snakemake.output[0], n_cert=snakemake.params.n_cert)
