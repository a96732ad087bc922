from hjcp.jobs import job
from hjcp.training import train_member

with job(snakemake):
    train_member(int(snakemake.wildcards.seed), {**snakemake.params.train, "threads": snakemake.threads,
                 "device": snakemake.params.device}, snakemake.output.member,
                 csv=snakemake.output.curve, env_options=snakemake.params.env)
