from hjcp.jobs import concat_job, job

with job(snakemake):
    concat_job(list(snakemake.input), snakemake.output[0])
