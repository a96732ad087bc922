import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import yaml

from hjcp.systems.highway import V_F, V_L, X_F, X_L
from hjcp.evaluate.names import subset_label

# Coordinates that one environment step leaves unchanged: a member that reads
# its value from one of them has a lower bound the test sets directly.
FIXED = (X_F, V_F, X_L, V_L)


class ColumnMember:
    """V(x) = x[:, col] - offset; pi_safe(x) = a constant control that identifies the member."""

    def __init__(self, col: int, label: float, offset: float = 0.0):
        self.col, self.label, self.offset = col, label, offset
        self.calls = 0

    def value(self, x):
        return x[:, self.col] - self.offset

    def action(self, x):
        self.calls += x.shape[0]
        return torch.tensor([-0.9, self.label], dtype=x.dtype).expand(x.shape[0], 2).clone()


def state_with(values, dtype=torch.float64):
    """One row per entry of ``values``; entry i sets the FIXED coordinates of row i."""
    rows = []
    for vals in values:
        x = torch.tensor([0.5, 12.0, 1.0, 1.0, 2.0, 2.0, 1.5707963, 1.8, 6.0, 1.0], dtype=dtype)
        for col, v in zip(FIXED, vals):
            x[col] = v
        rows.append(x)
    return torch.stack(rows)


# Fixtures that run the workflow: a test that uses one is slow (`pytest -m "not slow"` leaves it out), as is a
# test marked @pytest.mark.slow, which runs Snakemake, the CLI or a real training run by itself.
WORKFLOW_FIXTURES = {"smoke_run", "smoke_report", "fresh", "trigger_run", "known_answer_run"}


def pytest_collection_modifyitems(config, items):
    for item in items:
        if WORKFLOW_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)


ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "tests" / "smoke.yaml"
SMOKE_RESULTS = "results/smoke"  # the smoke config's `results:` folder
# The smoke run's shape, read from its config so that the tests follow it: the members, the full ensemble
# (the one audited, certified and risk-controlled in every mode), and Table 2's prefix subsets.
SMOKE_CONFIG = yaml.safe_load(SMOKE.read_text())
SMOKE_SEEDS = list(SMOKE_CONFIG["seeds"])
SMOKE_FULL = subset_label(SMOKE_SEEDS)
SMOKE_SUBSETS = list(SMOKE_CONFIG["evaluation"]["subsets"])
SMOKE_ALPHAS = list(SMOKE_CONFIG["alphas"])
# Every controller the smoke run evaluates: pi_nom, each member, each subset under both strategies, and the full
# ensemble in the two other calibration modes. All but pi_nom (a rule of its own) get one evaluate job each.
SMOKE_CONTROLLERS = ["nominal", *(f"member{s}" for s in SMOKE_SEEDS),
                     *(f"ensemble{sub}_{st}" for sub in SMOKE_SUBSETS for st in ("single", "multiple")),
                     *(f"ensemble{SMOKE_FULL}_{st}_{mode}" for st in ("single", "multiple")
                       for mode in ("bonferroni", "joint"))]
SMOKE_EVALUATE_JOBS = len(SMOKE_CONTROLLERS) - 1


def snakemake(*args, cwd=ROOT, check=True):
    """Run snakemake; put --configfile last, since it takes every following word as a file."""
    cmd = [sys.executable, "-m", "snakemake", *args]
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    if check and proc.returncode != 0:
        raise AssertionError(f"{' '.join(cmd)} failed:\n{proc.stdout[-4000:]}\n{proc.stderr[-4000:]}")
    return proc


def copy_workflow(dest: Path) -> Path:
    """The workflow without any results, as on a fresh clone."""
    for item in ("Snakefile", "config.yaml", "configs", "workflow", "profiles", "src"):
        src = ROOT / item
        (shutil.copytree if src.is_dir() else shutil.copy)(src, dest / item)
    return dest


# Files of a full run, in the default results/ folder, that the smoke run must leave alone.
REAL_RUN_SENTINELS = {
    "results/members/seed1.pt": b"a full run's member",
    "results/tables/table1.md": b"a full run's Table 1\n",
    "results/eval/summary.csv": b"controller,trials\nmember1,1000\n",
}


@pytest.fixture(scope="session")
def smoke_run(tmp_path_factory):
    """A real run of the whole DAG on the smoke config (`all` and the `deployment` and `draws` targets), in a
    fresh copy of the workflow (shared by test modules).

    The folder already holds some of a full run's files (REAL_RUN_SENTINELS), as the
    checkout of a user who ran `make run` would.
    """
    work = copy_workflow(tmp_path_factory.mktemp("smoke"))
    shutil.copy(SMOKE, work / "smoke.yaml")
    for relative, content in REAL_RUN_SENTINELS.items():
        (work / relative).parent.mkdir(parents=True, exist_ok=True)
        (work / relative).write_bytes(content)
    snakemake("-c2", "all", "deployment", "draws", "--configfile", "smoke.yaml", cwd=work)
    return work


def outcome_cells(rates: dict[str, int], trials: int = 20, alpha: float = 0.06):
    """Evaluation cells in which controller c violates its first ``rates[c]`` trials and succeeds in the rest."""
    import pandas as pd

    rows = []
    for c, violations in rates.items():
        kind = "ensemble" if c.startswith("ensemble") else "nominal" if c == "nominal" else "member"
        for t in range(trials):
            rows.append({"controller": c, "kind": kind, "members": "", "strategy": c.rpartition("_")[2],
                         "alpha": alpha, "trial": t, "violated": t < violations, "success": t >= violations,
                         "timed_out": False, "safe_fraction": 0.5})
    return pd.DataFrame(rows)
