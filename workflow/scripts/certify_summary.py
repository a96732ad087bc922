from hjcp.pipeline.jobs import certify_summary_job, job

with job(snakemake):
    certify_summary_job(snakemake.input.certificates, snakemake.output.summary, n_cert=snakemake.params.n_cert)
