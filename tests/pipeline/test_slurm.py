"""The workflow through profiles/slurm on a real SLURM controller: a one-node cluster on localhost, started by
the repository's own script (scripts/slurm-local.sh), where it can run (root with apt-get, as in CI).

A part of the smoke DAG submitted job by job to slurmctld (a member's training, calibration and quantiles, its
evaluation cells, and a group of selection and nominal cells, the profile's one group) writes the same bytes as
the local smoke run; a job cancelled mid-run (scancel) fails the run cleanly, without its outputs, and the same
command then completes it with those bytes. The part, not the whole DAG, keeps `make test` within its time:
every rule the profile treats differently (a group, resources per rule, local rules) is in it. The runs start in
the background when the test is collected (tests/slurm_local.py), beside the smoke run."""

from __future__ import annotations

import pytest

from conftest import SMOKE_RESULTS, smoke_digests

pytestmark = pytest.mark.slow


def test_the_smoke_dag_through_slurm_writes_the_local_runs_bytes_and_survives_a_cancelled_job(
        slurm_run, smoke_run):
    first = slurm_run.first_output
    assert slurm_run.cancelled is not None, "no job of the run was seen running on the cluster:\n" + first[-3000:]
    assert slurm_run.first_returncode not in (0, None), first[-3000:]  # failed, not killed at its limit
    assert "Error in rule train" in first and "CANCELLED" in first, first[-3000:]
    # no output of the cancelled job (whichever member's training ran first), as its error names them
    outputs = slurm_run.failed_outputs
    assert outputs and all(o.startswith(f"{SMOKE_RESULTS}/members/") for o in outputs), first[-3000:]
    assert slurm_run.left_outputs == [] and slurm_run.left_temporary == []  # nothing half-written

    # The same command again (a cancelled job leaves Snakemake's lock released) completes the part.
    log = slurm_run.again_output
    assert slurm_run.again_returncode == 0, log[-4000:]
    submitted = log.count("has been submitted with SLURM jobid")
    assert submitted > 0  # on the cluster, not here
    assert "slurm_logs/group_cells" in log  # the cells went as one group job (the plugin deletes its log after)
    print(f"part of the smoke DAG through profiles/slurm after a cancelled job: {slurm_run.again_wall:.0f} s, "
          f"{submitted} cluster jobs")

    ours, local = smoke_digests(slurm_run.work), smoke_digests(smoke_run)
    assert set(ours) <= set(local) and len(ours) >= len(slurm_run.targets)
    assert [k for k in ours if ours[k] != local[k]] == []
