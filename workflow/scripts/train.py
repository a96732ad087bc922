from hjcp.config import training_recipe
from hjcp.jobs import job
from hjcp.provenance import logging_only
from hjcp.training import train_member

with job(snakemake):
    # Logging-only keys are no rule parameter (changing them reruns nothing), so they come from the config.
    train = {**snakemake.params.train, **logging_only("train", training_recipe(snakemake.config)),
             "threads": snakemake.threads, "device": snakemake.params.device}
    train_member(int(snakemake.wildcards.seed), train, snakemake.output.member, csv=snakemake.output.curve,
                 env_options=snakemake.params.env)
