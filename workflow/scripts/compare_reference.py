from pathlib import Path

from hjcp.pipeline.jobs import job, stem
from hjcp.report.compare import compare_job

with job(snakemake):
    out = snakemake.output.comparison[0]  # results/comparison.csv: the results folder is where it goes
    compare_job(str(Path(out).parent), snakemake.params.reference, stem(out))
