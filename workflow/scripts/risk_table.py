from hjcp.jobs import job, risk_table_job, stem

with job(snakemake):
    risk_table_job(list(snakemake.input), stem(snakemake.output[0]))
