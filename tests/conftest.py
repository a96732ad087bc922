import json
import os
import re
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import torch
import yaml

from hjcp.systems.highway import V_F, V_L, X_F, X_L
from hjcp.evaluate.names import subset_label
from slurm_local import Skip as SlurmSkip, SlurmRun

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
WORKFLOW_FIXTURES = {"smoke_run", "smoke_report", "fresh", "trigger_run", "known_answer_run", "slurm_run"}
# The suite's real workflow runs (the smoke run, the known answer and the run through SLURM) start in the
# background as soon as the tests are collected (see WorkflowRun and slurm_local.SlurmRun); the tests that wait
# for one run last, those of the shorter runs first, so that the unit tests run while the workflow does.
ORDER = {"smoke_run": 2, "smoke_report": 2, "trigger_run": 2, "known_answer_run": 3, "slurm_run": 4, "fresh": 1}


def pytest_collection_modifyitems(config, items):
    for item in items:
        if WORKFLOW_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)
    waits = {item: max([ORDER.get(f, 0) for f in getattr(item, "fixturenames", ())] or [0]) for item in items}
    items[:] = sorted(items, key=lambda item: waits[item])  # stable: each group keeps the files' order


def pytest_collection_finish(session):
    """Start each workflow run that a collected test will wait for (none under ``--collect-only``)."""
    if session.config.option.collectonly:
        return
    wanted = {f for item in session.items for f in getattr(item, "fixturenames", ())}
    for name, run in RUNS.items():
        if run.fixtures & wanted:
            run.start()


def pytest_sessionfinish(session, exitstatus):
    for run in RUNS.values():
        run.stop()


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


def workflow_config(*overlays: str, overrides: dict | None = None) -> dict:
    """The config the Snakefile runs with: config.yaml, then each ``--configfile`` over it (and ``overrides``
    last), validated with the schema's defaults filled in."""
    from snakemake.utils import update_config

    from hjcp.pipeline.config_checks import validate_config

    config = yaml.safe_load((ROOT / "config.yaml").read_text())
    for overlay in overlays:
        update_config(config, yaml.safe_load((ROOT / overlay).read_text()))
    if overrides:
        update_config(config, overrides)
    return validate_config(config)


def snakemake(*args, cwd=ROOT, check=True):
    """Run snakemake; put --configfile last, since it takes every following word as a file."""
    cmd = [sys.executable, "-m", "snakemake", *args]
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    if check and proc.returncode != 0:
        raise AssertionError(f"{' '.join(cmd)} failed:\n{proc.stdout[-4000:]}\n{proc.stderr[-4000:]}")
    return proc


def smoke_digests(root: Path) -> dict[str, str]:
    """Every output under the smoke results of ``root`` (a workflow folder), but the logs and the timings."""
    import hashlib

    results = root / SMOKE_RESULTS
    return {str(p.relative_to(results)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(results.rglob("*")) if p.is_file() and p.relative_to(results).parts[0]
            not in ("logs", "benchmarks")}


def copy_workflow(dest: Path) -> Path:
    """The workflow without any results, as on a fresh clone."""
    for item in ("Snakefile", "config.yaml", "configs", "workflow", "profiles", "src", "reference"):
        src = ROOT / item
        (shutil.copytree if src.is_dir() else shutil.copy)(src, dest / item)
    return dest


# Files of a full run, in the default results/ folder, that the smoke run must leave alone.
REAL_RUN_SENTINELS = {
    "results/members/seed1.pt": b"a full run's member",
    "results/tables/table1.md": b"a full run's Table 1\n",
    "results/eval/summary.csv": b"controller,trials\nmember1,1000\n",
}


class WorkflowRun:
    """A real workflow run that the session starts in the background, in a fresh copy of the workflow, as soon
    as its tests are collected; the fixture that needs it waits for it (and starts it if nothing did)."""

    def __init__(self, name: str, args, fixtures, prepare=None, nice: int = 0, record_streams: bool = False):
        self.name, self.args, self.fixtures, self.prepare, self.nice = name, list(args), set(fixtures), prepare, nice
        self.record_streams = record_streams  # every random stream its jobs draw, in <work>/streams.log
        self.proc = self.work = self.log = None

    def start(self) -> None:
        if self.proc is not None:
            return
        import tempfile

        self.root = Path(tempfile.mkdtemp(prefix=f"hjcp-{self.name}-"))
        self.work = copy_workflow(self.root)
        if self.prepare:
            self.prepare(self.work)
        self.log = self.root / "snakemake.log"
        cmd = [sys.executable, "-m", "snakemake", *self.args]
        if self.nice:
            cmd = ["nice", "-n", str(self.nice), *cmd]  # behind the unit tests and the other run, on 2 cores
        env = dict(os.environ)
        if self.record_streams:
            from hjcp.core.seeding import STREAM_LOG

            env[STREAM_LOG] = str(self.work / "streams.log")
        with open(self.log, "w") as log:
            self.proc = subprocess.Popen(cmd, cwd=self.work, stdout=log, stderr=subprocess.STDOUT,
                                         start_new_session=True, env=env)

    def wait(self) -> Path:
        self.start()
        if self.proc.wait() != 0:
            raise AssertionError(f"snakemake {' '.join(self.args)} failed:\n{self.log.read_text()[-6000:]}")
        return self.work

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, 9)
            self.proc.wait()
        if self.proc is not None:
            shutil.rmtree(self.root, ignore_errors=True)


def _prepare_smoke(work: Path) -> None:
    """The smoke run's folder already holds some of a full run's files (REAL_RUN_SENTINELS), as the checkout of
    a user who ran `make run` would."""
    shutil.copy(SMOKE, work / "smoke.yaml")
    for relative, content in REAL_RUN_SENTINELS.items():
        (work / relative).parent.mkdir(parents=True, exist_ok=True)
        (work / relative).write_bytes(content)


# The known answer runs on two of the double integrator's members (its goals are per member), niced, so that
# the smoke run and the unit tests come first and it takes the cores they leave.
KNOWN_ANSWER = ("configs/double_integrator.yaml", "tests/known_answer_members.yaml")
RUNS = {
    "smoke": WorkflowRun("smoke", ["-c2", "all", "deployment", "draws", "adaptive", "--configfile", "smoke.yaml"],
                         {"smoke_run", "smoke_report", "trigger_run"}, _prepare_smoke, record_streams=True),
    "known answer": WorkflowRun("known_answer", ["-c2", "known_answer", "--configfile",
                                                 *(str(ROOT / path) for path in KNOWN_ANSWER)],
                                {"known_answer_run"}, nice=10),
    "slurm": SlurmRun(ROOT / "scripts" / "slurm-local.sh", SMOKE, SMOKE_RESULTS, copy_workflow),
}


@pytest.fixture(scope="session")
def smoke_run():
    """A real run of the whole DAG on the smoke config (`all` and the `deployment`, `draws` and `adaptive`
    targets), in a fresh copy of the workflow, beside some of a full run's files (shared by test modules)."""
    return RUNS["smoke"].wait()


@pytest.fixture(scope="session")
def known_answer_run():
    """The double integrator's known-answer target from an empty results folder, on two members."""
    return RUNS["known answer"].wait()


@pytest.fixture(scope="session")
def slurm_run():
    """A part of the smoke DAG through profiles/slurm on the local cluster, a job of it cancelled, then run
    again (slurm_local.SlurmRecord); skipped where the cluster cannot run."""
    try:
        return RUNS["slurm"].wait()
    except SlurmSkip as reason:
        pytest.skip(str(reason))


# Tiny members: DDPGConfig's fields (a recipe as a checkpoint stores it), for tests that need a real member fast.
TINY_RECIPE = dict(hidden_sizes=[16, 16], n_envs=8, batch_size=32, total_updates=60, warmup_steps=10, eval_every=30,
                   eval_trials=10, eval_calibration=20, log_every=10, probe_states=16)
STAGE = {"seeds": (1, 2), "alphas": (0.06, 0.2), "n_cal": 200, "n_fresh": 50, "horizon": 60, "trials": 40,
         "n_cert": (20, 50)}


@pytest.fixture(scope="session")
def stage_files(tmp_path_factory):
    """One good file of each kind that the stages hand each other, written by the library's own jobs on two
    tiny members, in a results folder laid out as the workflow's (hjcp.core.layout), without the workflow:
    members, calibration tables and fresh states, quantiles, the joint residuals and a joint quantile file,
    pi_nom's cell and member 1's cells with their (b) states, a certificate and the evaluation summary."""
    from hjcp.core.layout import Layout
    from hjcp.pipeline import jobs
    from hjcp.pipeline.train_member import train_member

    layout = Layout(tmp_path_factory.mktemp("stage") / "results")
    seeds, alphas, n_cal = STAGE["seeds"], STAGE["alphas"], STAGE["n_cal"]
    run = {"env": {}, "device": "cpu"}
    Path(layout.member(1)).parent.mkdir(parents=True)  # as Snakemake makes an output's folder
    for seed in seeds:
        train_member(seed, TINY_RECIPE, layout.member(seed), csv=layout.training_log(seed), log=lambda line: None)
        jobs.calibrate_job(layout.member(seed), layout.calibration(seed), seed=seed, n_cal=n_cal,
                           horizon=STAGE["horizon"], fresh_csv=layout.fresh(seed), n_fresh=STAGE["n_fresh"], **run)
        for alpha in alphas:
            jobs.quantile_job(layout.calibration(seed), layout.quantile(seed, alpha), seed=seed, alpha=alpha,
                              n_cal=n_cal)
        jobs.quantiles_job([layout.quantile(seed, a) for a in alphas], layout.member_quantiles(seed), seed=seed)
    jobs.joint_residuals_job([layout.member(s) for s in seeds], layout.joint_residuals("1-2"), seeds=list(seeds),
                             n_cal=n_cal, n_fresh=STAGE["n_fresh"], horizon=STAGE["horizon"], **run)
    jobs.ensemble_quantiles_job([layout.calibration(s) for s in seeds], layout.joint_residuals("1-2"),
                                layout.owner_quantile("ensemble1-2_joint", 0.06), seeds=list(seeds), mode="joint",
                                alpha=0.06, n_cal=n_cal)
    jobs.evaluate_job("nominal", [], [], layout.cell("nominal"), alpha=None, trials=STAGE["trials"], seed=0, **run)
    jobs.evaluate_controller_job("member1", [layout.member(1)], [layout.quantile(1, a) for a in alphas],
                                 [layout.cell("member1", a) for a in alphas], trials=STAGE["trials"], seed=0,
                                 deployed=[layout.deployed("member1", a) for a in alphas], **run)
    jobs.certify_job("member1", [layout.member(1)], [layout.quantile(1, 0.06)], layout.certificate("member1", 0.06),
                     alpha=0.06, n_cert=list(STAGE["n_cert"]), delta=0.05, seed=0, **run)
    jobs.summary_job([layout.cell("nominal")] + [layout.cell("member1", a) for a in alphas], layout.eval_summary(),
                     trials=STAGE["trials"])
    return layout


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


RULE = re.compile(r"^rule (\w+):(.*?)(?=^rule |\Z)", re.S | re.M)


def rule_entries() -> dict[str, tuple[str, str]]:
    """Each workflow rule's code entry, read from the rule files, with the script it runs."""
    entries = {}
    for path in sorted((ROOT / "workflow/rules").glob("*.smk")):
        for name, body in RULE.findall(path.read_text()):
            code = re.search(r'code=library_code\("([^"]+)"\)', body)
            script = re.search(r'script:\s*\n\s*"\.\./scripts/([\w.]+)"', body)
            if script:  # `rule all` runs nothing
                assert code, f"rule {name} has no code parameter: an edit to its library code would rerun nothing"
                entries[name] = (code.group(1), script.group(1))
    return entries


def edited_digests(tmp_path: Path, entries, edits) -> dict:
    """The code digest (hjcp.pipeline.provenance) of each of ``entries`` in a copy of src/hjcp, before any edit
    (key ``"before"``) and after each edit alone, in one fresh interpreter (the digests are cached per process;
    the caches are dropped for the edited module only), with the modules each entry reaches (``"reached"``).
    ``edits`` maps a name to ``(module, old, new)``: the text ``old`` of the module replaced by ``new``, or,
    with ``old`` None, ``new`` appended."""
    package = tmp_path / "src" / "hjcp"
    shutil.copytree(ROOT / "src/hjcp", package, ignore=shutil.ignore_patterns("__pycache__"))
    code = textwrap.dedent(f"""
        import json
        from hjcp.pipeline import provenance as p
        entries, edits = json.loads({json.dumps(json.dumps(sorted(entries)))}), json.loads({json.dumps(json.dumps(edits))})
        trees, parts = {{}}, {{}}
        tree_of, part_of = p._module_tree.__wrapped__, p._reached_part.__wrapped__
        p._module_tree = lambda m: trees[m] if m in trees else trees.setdefault(m, tree_of(m))
        p._reached_part = lambda m, f: parts[(m, f)] if (m, f) in parts else parts.setdefault((m, f), part_of(m, f))

        def drop(module):
            for cache in (trees, parts):
                for key in [k for k in cache if (k[0] if isinstance(k, tuple) else k) == module]:
                    del cache[key]

        def digests():
            return {{e: p.code_digest.__wrapped__(e, "hjcp.pipeline.jobs:job") for e in entries}}

        out = {{"before": digests(), "reached": {{e: sorted(p.reached_modules(e, "hjcp.pipeline.jobs:job"))
                                                for e in entries}}}}
        for name, (module, old, new) in edits.items():
            path = p._module_file(module)
            text = path.read_text()
            assert old is None or text.count(old) == 1, (module, old)
            path.write_text(text + new if old is None else text.replace(old, new))
            drop(module)
            out[name] = digests()
            path.write_text(text)
            drop(module)
        print(json.dumps(out))
        """)
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": str(tmp_path / "src")})
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)
