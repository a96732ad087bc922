"""The workflow through profiles/slurm on a real SLURM controller: a one-node cluster on localhost, started by
the repository's own script (scripts/slurm-local.sh), where it can run (root with apt-get, as in CI).

A part of the smoke DAG submitted job by job to slurmctld (a member's training, calibration and quantiles, its
evaluation cells, and a group of selection and nominal cells, the profile's one group) writes the same bytes as
the local smoke run; a job cancelled mid-run (scancel) fails the run cleanly, without its outputs, and the same
command then completes it with those bytes. The part, not the whole DAG, keeps `make test` within its time:
every rule the profile treats differently (a group, resources per rule, local rules) is in it."""

from __future__ import annotations

import getpass
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import ROOT, SMOKE, SMOKE_RESULTS, copy_workflow, smoke_digests

pytestmark = pytest.mark.slow

SCRIPT = ROOT / "scripts" / "slurm-local.sh"
# No accounting database on the local cluster: job states come from squeue, and no account is given.
SLURM_ARGS = ["--profile", "profiles/slurm", "--slurm-status-command", "squeue", "--slurm-no-account",
              "--slurm-init-seconds-before-status-checks", "1", "--seconds-between-status-checks", "1",
              "--latency-wait", "5"]


@pytest.fixture(scope="module")
def cluster():
    if shutil.which("sbatch") is None and (os.geteuid() != 0 or shutil.which("apt-get") is None):
        pytest.skip("no SLURM here, and scripts/slurm-local.sh can install it only as root with apt-get")
    conf = Path("/etc/slurm/slurm.conf")
    if conf.is_file() and "scripts/slurm-local.sh" not in conf.read_text():
        pytest.skip("this machine has a SLURM configuration of its own; the test runs only on the local cluster "
                    "that scripts/slurm-local.sh writes")
    started = subprocess.run([str(SCRIPT), "start"], capture_output=True, text=True, timeout=900)
    if started.returncode != 0:
        pytest.skip(f"scripts/slurm-local.sh could not start a local cluster: {started.stderr.strip()}")
    yield started.stdout.strip()
    subprocess.run(["scancel", f"--user={getpass.getuser()}"], capture_output=True)


# Member 1's cells, pi_nom's, and the selection cells of members 1 and 2 at tables.alpha (the run writes those:
# the group of cells gets three).
TARGETS = [f"{SMOKE_RESULTS}/eval/cells/member1/alpha0.06.csv", f"{SMOKE_RESULTS}/eval/cells/nominal.csv",
           *(f"{SMOKE_RESULTS}/eval/selection/member{s}/alpha0.06.csv" for s in (1, 2))]


def _command() -> list[str]:
    return [sys.executable, "-m", "snakemake", *SLURM_ARGS, *TARGETS, "--configfile", "smoke.yaml"]


def _running() -> list[str]:
    """The ids of the cluster's running jobs."""
    out = subprocess.run(["squeue", "--noheader", "--format=%i", "--states=RUNNING", f"--user={getpass.getuser()}"],
                         capture_output=True, text=True).stdout
    return [line.strip() for line in out.splitlines() if line.strip()]


def test_the_smoke_dag_through_slurm_writes_the_local_runs_bytes_and_survives_a_cancelled_job(
        cluster, smoke_run, tmp_path):
    (tmp_path / "slurm").mkdir()
    work = copy_workflow(tmp_path / "slurm")
    shutil.copy(SMOKE, work / "smoke.yaml")
    # A job cancelled while it runs: the first one seen running, the member's training (the part's first job).
    proc = subprocess.Popen(_command(), cwd=work, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    try:
        deadline, cancelled = time.monotonic() + 300, None
        while time.monotonic() < deadline and cancelled is None and proc.poll() is None:
            running = _running()
            if running and subprocess.run(["scancel", running[0]], capture_output=True).returncode == 0:
                cancelled = running[0]
            time.sleep(0.2)
        assert cancelled is not None, "no job of the run was seen running on the cluster"
        out, _ = proc.communicate(timeout=900)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, 9)
            proc.wait()
    assert proc.returncode != 0, out[-3000:]
    assert "Error in rule train" in out and "CANCELLED" in out, out[-3000:]
    # no output of the cancelled job (whichever member's training ran first), as its error names them
    failed = re.search(r"Error in rule train:.*?\n\s*output: ([^\n]+)", out, re.S)
    assert failed, out[-3000:]
    outputs = [o.strip() for o in failed.group(1).split(",")]
    assert outputs and all(o.startswith(f"{SMOKE_RESULTS}/members/") for o in outputs), outputs
    assert not any((work / o).exists() for o in outputs), outputs
    assert not list((work / SMOKE_RESULTS).rglob("*.tmp"))  # nothing half-written

    # The same command again (a cancelled job leaves Snakemake's lock released) completes the part.
    started = time.monotonic()
    again = subprocess.run(_command(), cwd=work, capture_output=True, text=True, timeout=1800)
    wall = time.monotonic() - started
    log = again.stdout + again.stderr
    assert again.returncode == 0, log[-4000:]
    submitted = log.count("has been submitted with SLURM jobid")
    assert submitted > 0  # on the cluster, not here
    assert "slurm_logs/group_cells" in log  # the cells went as one group job (the plugin deletes its log after)
    print(f"part of the smoke DAG through profiles/slurm after a cancelled job: {wall:.0f} s, {submitted} "
          "cluster jobs")

    ours, local = smoke_digests(work), smoke_digests(smoke_run)
    assert set(ours) <= set(local) and len(ours) >= len(TARGETS)
    assert [k for k in ours if ours[k] != local[k]] == []
