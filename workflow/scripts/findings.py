from pathlib import Path

from hjcp.pipeline.jobs import job
from hjcp.report.findings import findings_job

with job(snakemake):
    out = snakemake.output.findings  # results/findings.md: the results folder is where it goes
    findings_job(snakemake.input.tables, out, root=str(Path(out).parent))
