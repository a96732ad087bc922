"""The suite's run through profiles/slurm on a one-node SLURM cluster on localhost (scripts/slurm-local.sh),
started in the background as soon as its test is collected, as the smoke run is (tests/conftest.py).

Its jobs wait on the cluster's queue and status checks more than they compute, so it runs beside the smoke run
and the unit tests instead of after them. What the test asserts (tests/pipeline/test_slurm.py) it reads from
the record that ``SlurmRun.wait`` returns: the cancelled run's output and what it left on disk, then the rerun's.
"""

from __future__ import annotations

import getpass
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from collections.abc import Callable
from pathlib import Path

# No accounting database on the local cluster: job states come from squeue, and no account is given.
SLURM_ARGS = ["--profile", "profiles/slurm", "--slurm-status-command", "squeue", "--slurm-no-account",
              "--slurm-init-seconds-before-status-checks", "1", "--seconds-between-status-checks", "1",
              "--latency-wait", "5"]


def targets(results: str) -> list[str]:
    """Member 1's cells, pi_nom's, and the selection cells of members 1 and 2 at tables.alpha, under the smoke
    config's ``results`` folder (the run writes those: the group of cells gets three)."""
    return [f"{results}/eval/cells/member1/alpha0.06.csv", f"{results}/eval/cells/nominal.csv",
            *(f"{results}/eval/selection/member{s}/alpha0.06.csv" for s in (1, 2))]


def command(results: str) -> list[str]:
    return [sys.executable, "-m", "snakemake", *SLURM_ARGS, *targets(results), "--configfile", "smoke.yaml"]


def running_jobs() -> list[str]:
    """The ids of the cluster's running jobs."""
    out = subprocess.run(["squeue", "--noheader", "--format=%i", "--states=RUNNING", f"--user={getpass.getuser()}"],
                         capture_output=True, text=True).stdout
    return [line.strip() for line in out.splitlines() if line.strip()]


def unavailable() -> str | None:
    """Why this machine cannot run the local cluster, or None."""
    if shutil.which("sbatch") is None and (os.geteuid() != 0 or shutil.which("apt-get") is None):
        return "no SLURM here, and scripts/slurm-local.sh can install it only as root with apt-get"
    conf = Path("/etc/slurm/slurm.conf")
    if conf.is_file() and "scripts/slurm-local.sh" not in conf.read_text():
        return ("this machine has a SLURM configuration of its own; the test runs only on the local cluster that "
                "scripts/slurm-local.sh writes")
    return None


@dataclass
class SlurmRecord:
    """What the two runs did: ``work`` (the workflow folder), the first run's exit status and output, the job it
    cancelled, the outputs of its failed training and which of them (and which ``*.tmp`` files) it left behind;
    then the rerun's exit status, output and wall seconds. A run killed at its time limit has status None."""

    work: Path
    targets: list[str]
    first_returncode: int | None = None  # None: killed at its time limit
    first_output: str = ""
    cancelled: str | None = None
    failed_outputs: list[str] = field(default_factory=list)
    left_outputs: list[str] = field(default_factory=list)
    left_temporary: list[str] = field(default_factory=list)
    again_returncode: int | None = None
    again_output: str = ""
    again_wall: float = 0.0


class Skip(Exception):
    pass


class SlurmRun:
    """The cluster started, a job of the part cancelled while it runs (the first one seen running: a member's
    training, the part's first job), then the same command again; in a thread, from ``start`` on. ``stop``
    (the session's end) kills the current run and keeps the thread from launching another."""

    fixtures = {"slurm_run"}

    def __init__(self, script: Path, smoke: Path, results: str, copy_workflow: Callable[[Path], Path]):
        """``script``: scripts/slurm-local.sh; ``smoke``: the smoke config, whose ``results`` folder it writes;
        ``copy_workflow``: makes a fresh copy of the workflow in a folder and returns it."""
        self.script, self.smoke, self.results, self.copy_workflow = script, smoke, results, copy_workflow
        self.thread: threading.Thread | None = None
        self.outcome: SlurmRecord | BaseException | None = None
        self.proc: subprocess.Popen | None = None
        self.root: Path | None = None
        self.cluster_started = False  # only then are there jobs of ours to cancel
        self.stopping = False
        self.lock = threading.Lock()

    def start(self) -> None:
        if self.thread is None:
            self.thread = threading.Thread(target=self._run, name="slurm-run", daemon=True)
            self.thread.start()

    def wait(self) -> SlurmRecord:
        self.start()
        self.thread.join()
        if isinstance(self.outcome, BaseException):
            raise self.outcome
        return self.outcome

    def stop(self) -> None:
        with self.lock:
            self.stopping = True
            self._kill()
        if self.thread is not None:
            self.thread.join(timeout=60)
        with self.lock:
            self._kill()
        if self.cluster_started:
            try:
                subprocess.run(["scancel", f"--user={getpass.getuser()}"], capture_output=True)
            except OSError:
                pass
        if self.root is not None:
            shutil.rmtree(self.root, ignore_errors=True)

    def _kill(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, 9)
            except ProcessLookupError:  # it ended in between
                pass

    def _launch(self, work: Path) -> subprocess.Popen:
        with self.lock:
            if self.stopping:
                raise RuntimeError("the session ended before the SLURM run could start")
            self.proc = subprocess.Popen(command(self.results), cwd=work, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                         text=True, start_new_session=True)
            return self.proc

    def _finish(self, proc: subprocess.Popen, timeout: float) -> tuple[int | None, str]:
        """The run's exit status and output; a run past ``timeout`` is killed, and its status reads None."""
        try:
            out, _ = proc.communicate(timeout=timeout)
            return proc.returncode, out
        except subprocess.TimeoutExpired:
            with self.lock:
                self._kill()
            out, _ = proc.communicate()  # what it wrote before the limit too: a retried communicate loses nothing
            return None, (out or "") + f"\n(killed after {timeout:.0f} s)"
        finally:
            if proc.poll() is None:
                with self.lock:
                    self._kill()
                proc.wait()

    def _run(self) -> None:
        try:
            self.outcome = self._both_runs()
        except BaseException as error:  # handed to the test by wait()
            self.outcome = error

    def _both_runs(self) -> SlurmRecord:
        reason = unavailable()
        if reason:
            raise Skip(reason)
        started = subprocess.run([str(self.script), "start"], capture_output=True, text=True, timeout=900)
        if started.returncode != 0:
            raise Skip(f"scripts/slurm-local.sh could not start a local cluster: {started.stderr.strip()}")
        self.cluster_started = True
        self.root = Path(tempfile.mkdtemp(prefix="hjcp-slurm-"))
        work = self.copy_workflow(self.root)
        shutil.copy(self.smoke, work / "smoke.yaml")
        record = SlurmRecord(work=work, targets=targets(self.results))

        proc = self._launch(work)
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and record.cancelled is None and proc.poll() is None and not self.stopping:
            running = running_jobs()
            if running and subprocess.run(["scancel", running[0]], capture_output=True).returncode == 0:
                record.cancelled = running[0]
            time.sleep(0.2)
        record.first_returncode, record.first_output = self._finish(proc, 900)
        if record.cancelled is None or self.stopping:
            return record
        # the outputs of the cancelled job (whichever member's training ran first), as its error names them
        failed = re.search(r"Error in rule train:.*?\n\s*output: ([^\n]+)", record.first_output, re.S)
        record.failed_outputs = [o.strip() for o in failed.group(1).split(",")] if failed else []
        record.left_outputs = [o for o in record.failed_outputs if (work / o).exists()]
        record.left_temporary = [str(p) for p in (work / self.results).rglob("*.tmp")]

        # The same command again (a cancelled job leaves Snakemake's lock released) completes the part.
        began = time.monotonic()
        record.again_returncode, record.again_output = self._finish(self._launch(work), 1800)
        record.again_wall = time.monotonic() - began
        return record
