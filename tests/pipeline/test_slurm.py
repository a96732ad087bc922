"""The workflow through profiles/slurm on a real SLURM controller: a one-node cluster on localhost, started by
the repository's own script (scripts/slurm-local.sh), where it can run (root with apt-get, as in CI).

The smoke DAG submitted job by job to slurmctld writes the same bytes as the local smoke run; a job cancelled
mid-run (scancel) fails the run cleanly, without its outputs, and the same command then completes the DAG with
those bytes."""

from __future__ import annotations

import getpass
import hashlib
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import ROOT, SMOKE, SMOKE_RESULTS, copy_workflow

pytestmark = pytest.mark.slow

SCRIPT = ROOT / "scripts" / "slurm-local.sh"
# No accounting database on the local cluster: job states come from squeue, and no account is given.
SLURM_ARGS = ["--profile", "profiles/slurm", "--slurm-status-command", "squeue", "--slurm-no-account",
              "--slurm-init-seconds-before-status-checks", "5", "--latency-wait", "5"]


@pytest.fixture(scope="module")
def cluster():
    if shutil.which("sbatch") is None and (os.geteuid() != 0 or shutil.which("apt-get") is None):
        pytest.skip("no SLURM here, and scripts/slurm-local.sh can install it only as root with apt-get")
    started = subprocess.run([str(SCRIPT), "start"], capture_output=True, text=True, timeout=900)
    if started.returncode != 0:
        pytest.skip(f"scripts/slurm-local.sh could not start a local cluster: {started.stderr.strip()}")
    yield started.stdout.strip()
    subprocess.run(["scancel", f"--user={getpass.getuser()}"], capture_output=True)


def _digests(root: Path) -> dict[str, str]:
    """Every output under the smoke results, but the logs and the timings."""
    results = root / SMOKE_RESULTS
    return {str(p.relative_to(results)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(results.rglob("*")) if p.is_file() and p.relative_to(results).parts[0]
            not in ("logs", "benchmarks")}


def _command(*targets) -> list[str]:
    return [sys.executable, "-m", "snakemake", *SLURM_ARGS, *targets, "--configfile", "smoke.yaml"]


def _running() -> list[str]:
    """The ids of the cluster's running jobs."""
    out = subprocess.run(["squeue", "--noheader", "--format=%i", "--states=RUNNING"], capture_output=True,
                         text=True).stdout
    return [line.strip() for line in out.splitlines() if line.strip()]


def test_the_smoke_dag_through_slurm_writes_the_local_runs_bytes_and_survives_a_cancelled_job(
        cluster, smoke_run, tmp_path):
    (tmp_path / "slurm").mkdir()
    work = copy_workflow(tmp_path / "slurm")
    shutil.copy(SMOKE, work / "smoke.yaml")
    # A job cancelled while it runs (the first one seen running: a member's training, the DAG's first jobs).
    proc = subprocess.Popen(_command("all"), cwd=work, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    deadline, cancelled = time.monotonic() + 300, None
    while time.monotonic() < deadline and cancelled is None and proc.poll() is None:
        running = _running()
        if running:
            time.sleep(2)  # well into the job, past its start
            subprocess.run(["scancel", running[0]], check=True)
            cancelled = running[0]
        time.sleep(0.2)
    assert cancelled is not None, "no job of the run was seen running on the cluster"
    out, _ = proc.communicate(timeout=900)
    assert proc.returncode != 0, out[-3000:]
    assert "Error in rule" in out, out[-3000:]
    assert not list((work / SMOKE_RESULTS).rglob("*.tmp"))  # nothing half-written

    # The same command again (a cancelled job leaves Snakemake's lock released) completes the DAG.
    started = time.monotonic()
    again = subprocess.run(_command("all"), cwd=work, capture_output=True, text=True, timeout=1800)
    wall = time.monotonic() - started
    assert again.returncode == 0, (again.stdout + again.stderr)[-4000:]
    submitted = again.stdout.count("has been submitted with SLURM jobid") + \
        again.stderr.count("has been submitted with SLURM jobid")
    assert submitted > 0  # the jobs ran on the cluster, not here
    print(f"smoke DAG through profiles/slurm after a cancelled job: {wall:.0f} s, {submitted} cluster jobs")

    ours, local = _digests(work), _digests(smoke_run)
    shared = sorted(set(ours) & set(local))
    assert set(ours) <= set(local)  # `all` only: the local run also ran the deployment and draws targets
    assert [k for k in shared if ours[k] != local[k]] == []
