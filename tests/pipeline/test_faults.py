"""Nothing wrong gets through silently: one test case per fault, each ending in a named error or correct behaviour.

File faults corrupt a copy of a good stage file, written by the library's own jobs (the ``stage_files``
fixture), and read it back with the reader of the stage that consumes it; the error must name the file, the
problem and the fix. The workflow faults run Snakemake: divergence, and on copies of the smoke run a truncated
cell and kill-and-resume, and the smoke run beside a real run. What an edit reruns is
tests/pipeline/test_triggers.py's.
"""

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import torch
import yaml

from conftest import ROOT, SMOKE_ALPHAS, SMOKE_RESULTS, SMOKE_SEEDS, STAGE, TINY_RECIPE as TINY, copy_workflow, smoke_digests, snakemake
from hjcp import artifacts as io
from hjcp.evaluate.coverage import PICK_STREAM, deployment_from_frame, deployment_states
from hjcp.learn.config import DDPGConfig
from hjcp.learn.guard import DivergenceGuard, TrainingDivergedError
from hjcp.learn.ddpg import train
from hjcp.systems.highway import Highway
from hjcp.safety.filters import SwitchingFilter
from hjcp.learn.member import MemberFileError, load_member, read_checkpoint, save_member
from hjcp.core.rollout import NonFiniteStateError, simulate
from hjcp.core.seeding import stream
from hjcp.evaluate.trials import TrialSet


# -- faults in files handed from one stage to the next -------------------------------------------

def _lines(keep):
    def corrupt(path: Path):
        lines = path.read_text().splitlines(keepends=True)
        path.write_text("".join(keep(lines)))
    return corrupt


def _frame(change):
    def corrupt(path: Path):
        frame = pd.read_csv(path, keep_default_na=False, na_values=[""])
        change(frame)
        frame.to_csv(path, index=False)
    return corrupt


def _set(column, row, value):
    return _frame(lambda f: f.__setitem__(column, f[column].astype(object).where(f.index != row, value)))


def _json(change):
    def corrupt(path: Path):
        record = json.loads(path.read_text())
        change(record)
        path.write_text(json.dumps(record))
    return corrupt


def _bytes(data: bytes):
    return lambda path: path.write_bytes(data)


def _half(path: Path):
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


N_CAL, TRIALS = STAGE["n_cal"], STAGE["trials"]
CALIBRATION = ("calibration/seed1.csv", lambda p: io.read_scores(p, n_cal=N_CAL), "calibrate")
QUANTILE = ("quantiles/seed1/alpha0.06.json", lambda p: io.read_quantile(p, 0.06), "quantile")
ENSEMBLE_QUANTILE = ("quantiles/ensemble1-2_joint/alpha0.06.json",
                     lambda p: io.read_ensemble_quantiles(p, 0.06, STAGE["seeds"], "joint"), "ensemble_quantiles")
CELL = ("eval/cells/member1/alpha0.06.csv", lambda p: io.read_cell(p, trials=TRIALS), "evaluate")
NOMINAL_CELL = ("eval/cells/nominal.csv", lambda p: io.read_cell(p, trials=TRIALS), "evaluate_nominal")
CERTIFICATE = ("certify/member1_alpha0.06.csv", lambda p: io.read_certificate(p, STAGE["n_cert"]), "certify")
SUMMARY = ("eval/summary.csv", lambda p: io.read_summary(p, controllers=["nominal", "member1"], trials=TRIALS),
           "eval_summary")


FILE_FAULTS = {
    # calibration scores, read by the quantile rule
    "calibration: negative score": (CALIBRATION, _set("score", 3, -5.0), "negative score"),
    "calibration: infinite score": (CALIBRATION, _set("score", 3, "inf"), "non-finite"),
    "calibration: NaN score": (CALIBRATION, _set("score", 3, ""), "non-finite"),
    "calibration: non-numeric score": (CALIBRATION, _set("score", 3, "abc"), "non-finite"),
    "calibration: NaN V*": (CALIBRATION, _set("v_star", 0, ""), "'v_star'"),
    "calibration: no score column": (CALIBRATION, _frame(lambda f: f.pop("score")),
                                     "lacks the columns ['score']"),
    "calibration: truncated mid-file": (CALIBRATION, _half, "calibration rows"),
    "calibration: one row lost": (CALIBRATION, _lines(lambda ls: ls[:-1]), f"holds {N_CAL - 1} calibration rows"),
    "calibration: a duplicated row": (CALIBRATION, _lines(lambda ls: ls[:-1] + [ls[1]]), "each once"),
    "calibration: empty file": (CALIBRATION, _bytes(b""), "not a readable CSV"),
    "calibration: binary garbage": (CALIBRATION, _bytes(bytes(range(256)) * 4), "not a readable CSV"),
    "calibration: missing file": (CALIBRATION, lambda p: p.unlink(), "no such file"),
    # per-alpha quantiles, read by evaluation, tables and figures
    "quantile: negative q_hat": (QUANTILE, _json(lambda r: r.update(q_hat=-3.0)), "impossible"),
    "quantile: NaN q_hat": (QUANTILE, _bytes(b'{"alpha": 0.06, "q_hat": NaN}'), "impossible"),
    "quantile: text q_hat": (QUANTILE, _json(lambda r: r.update(q_hat="big")), "a number or"),
    "quantile: boolean q_hat": (QUANTILE, _json(lambda r: r.update(q_hat=True)), "a number or"),
    "quantile: no q_hat": (QUANTILE, _json(lambda r: r.pop("q_hat")), "not a quantile file"),
    "quantile: not JSON": (QUANTILE, _bytes(b"q_hat = 1.2\n"), "not a quantile file"),
    "quantile: another alpha's file": (QUANTILE, _json(lambda r: r.update(alpha=0.2)), "alpha = 0.2"),
    "quantile: missing file": (QUANTILE, lambda p: p.unlink(), "no such quantile file"),
    # an ensemble's quantiles in another calibration mode, read by its evaluation cells and certificates
    "ensemble quantile: negative q_hat": (ENSEMBLE_QUANTILE, _json(lambda r: r["q_hat"].update({"2": -1.0})),
                                          "q_hat of seed 2 = -1.0 is impossible"),
    "ensemble quantile: a member missing": (ENSEMBLE_QUANTILE, _json(lambda r: r["q_hat"].pop("2")),
                                            "one quantile per seed"),
    "ensemble quantile: another mode's file": (ENSEMBLE_QUANTILE, _json(lambda r: r.update(mode="bonferroni")),
                                               "mode 'bonferroni'"),
    "ensemble quantile: another alpha's file": (ENSEMBLE_QUANTILE, _json(lambda r: r.update(alpha=0.2)),
                                                "alpha = 0.2"),
    "ensemble quantile: missing file": (ENSEMBLE_QUANTILE, lambda p: p.unlink(), "no such ensemble quantile file"),
    # evaluation cells, read by the summary, the tables and the figures
    "cell: cut in half": (CELL, _half, "trials"),
    "cell: last trial lost": (CELL, _lines(lambda ls: ls[:-1]), f"holds {TRIALS - 1} trials"),
    "cell: one trial twice": (CELL, _lines(lambda ls: ls[:-1] + [ls[1]]), "each once"),
    "cell: extra trials": (CELL, _lines(lambda ls: ls + ls[1:3]), f"holds {TRIALS + 2} trials"),
    "cell: two outcomes in one trial": (CELL, _frame(lambda f: f.loc.__setitem__((0, ["violated", "success"]), True)),
                                        "exactly one of"),
    "cell: no outcome in one trial": (CELL, _frame(lambda f: f.loc.__setitem__((0, list(io.OUTCOMES)), False)),
                                      "exactly one of"),
    "cell: outcome not boolean": (CELL, _set("violated", 2, "maybe"), "True/False"),
    "cell: another controller's rows": (CELL, _set("controller", 0, "member2"), "its path names 'member1'"),
    "cell: wrong alpha": (CELL, _frame(lambda f: f.__setitem__("alpha", 0.2)), "alpha column"),
    "cell: NaN margin": (CELL, _set("margin_min", 4, ""), "'margin_min'"),
    "cell: safe fraction above 1": (CELL, _set("safe_fraction", 4, 1.5), "leaves [0, 1]"),
    "cell: no trial column": (CELL, _frame(lambda f: f.pop("trial")), "lacks the columns"),
    "cell: empty file": (CELL, _bytes(b""), "not a readable CSV"),
    "cell: nominal cell with an alpha": (NOMINAL_CELL, _frame(lambda f: f.__setitem__("alpha", 0.06)), "alpha column"),
    # certificates, read by the certificate summary and Fig. 3b
    "certificate: k above N_cert": (CERTIFICATE, _frame(lambda f: f.__setitem__("k", f.n_cert + 1)), "outside"),
    "certificate: wrong Beta": (CERTIFICATE, _frame(lambda f: f.__setitem__("beta_b", f.k)), "Beta parameters"),
    "certificate: an N_cert missing": (CERTIFICATE, _lines(lambda ls: ls[:-1]), "N_cert"),
    # the evaluation summary, read by users and benchmarks
    "summary: bogus controller row": (SUMMARY, _lines(lambda ls: ls + ["memb" + ls[1][ls[1].index(","):]]),
                                      "unexpected ['memb']"),
    "summary: a controller missing": (SUMMARY, _lines(lambda ls: ls[:1] + ls[2:]), "missing ['nominal']"),
    "summary: counts that do not add up": (SUMMARY, _frame(lambda f: f.__setitem__("timeouts", f.timeouts + 1)),
                                           "differ from trials"),
}


@pytest.mark.parametrize("fault", sorted(FILE_FAULTS))
def test_file_fault_is_named_with_its_fix(fault, stage_files, tmp_path):
    (relative, read, rule), corrupt, problem = FILE_FAULTS[fault]
    good = Path(stage_files.root) / relative
    read(good)  # the real file passes
    path = tmp_path / Path(relative)
    path.parent.mkdir(parents=True)
    shutil.copy(good, path)
    corrupt(path)
    with pytest.raises(io.ArtifactError) as err:
        read(path)
    message = str(err.value)
    assert str(path) in message and problem in message and f"--forcerun {rule}" in message, message


def test_infinite_quantile_reads_as_inf(tmp_path):
    path = tmp_path / "alpha0.001.json"
    path.write_text(json.dumps({"alpha": 0.001, "q_hat": "inf"}))
    assert io.read_quantile(path, 0.001) == math.inf


def test_history_that_is_not_a_log_is_named(stage_files, tmp_path):
    from hjcp.pipeline.report_jobs import member_figures_job

    L = stage_files
    history = tmp_path / "seed1.train.csv"
    history.write_text("update;critic_loss\n1;2\n")
    with pytest.raises(io.ArtifactError, match=f"{history}.*lacks the columns.*--forcerun train"):
        member_figures_job(L.member(1), history, L.calibration(1), L.member_quantiles(1), tmp_path / "a",
                           tmp_path / "b", seed=1)


# -- divergence and non-finite states -------------------------------------------------------------

def test_diverging_critic_stops_training_naming_seed_update_quantity(tmp_path):
    from hjcp.pipeline.train_member import train_member

    out = tmp_path / "seed4.pt"
    with pytest.raises(TrainingDivergedError, match=r"member 4: training diverged at update \d+: (critic|actor) loss = "):
        train_member(4, {**TINY, "critic_lr": 1000.0}, out, log=lambda line: None)
    assert not out.exists() and not list(tmp_path.iterdir())  # no checkpoint, no log, no temporary file


def test_diverging_actor_without_checkpoint_choice_stops_training():
    with pytest.raises(TrainingDivergedError, match="member 2: training diverged"):
        train(DDPGConfig(**{**TINY, "actor_lr": 1e6, "critic_lr": 1e4, "eval_alpha": None}), 2, log=lambda line: None, env=Highway())


def test_guard_catches_non_finite_weights_and_out_of_range_values():
    guard = DivergenceGuard(seed=7, margins=torch.tensor([-2.0, 5.0, 9.0]))
    assert guard.value_bound == 90.0
    guard.values(10, torch.tensor([89.0, -89.0]))
    with pytest.raises(TrainingDivergedError, match="member 7.*update 10: max \\|V\\| on the probe states = 95"):
        guard.values(10, torch.tensor([1.0, -95.0]))
    with pytest.raises(TrainingDivergedError, match="probe states = nan"):
        guard.values(3, torch.tensor([float("nan")]))
    net = torch.nn.Linear(2, 2)
    with torch.no_grad():
        net.weight[0, 0] = float("inf")
    with pytest.raises(TrainingDivergedError, match="update 5: critic 1 weight weight \\(1 non-finite"):
        guard.weights(5, {"critic 1": net})
    with pytest.raises(TrainingDivergedError, match="actor loss = nan"):
        guard.losses(1, torch.tensor(1.0), torch.tensor(float("nan")))


class NaNMember:
    env = Highway()

    def value(self, x):
        return torch.full(x.shape[:1], float("nan"))

    def action(self, x):
        return torch.full((x.shape[0], 2), float("nan"))


def test_nan_member_is_an_error_not_a_timeout():
    env = Highway()
    x0 = env.sample_initial(20, generator=stream("test", 1))
    with pytest.raises(NonFiniteStateError, match="SwitchingFilter.*non-finite state after step 1"):
        simulate(env, SwitchingFilter(NaNMember(), 1.0, env=env), x0)


def test_nan_initial_state_is_an_error():
    env = Highway()
    x0 = env.sample_initial(5, generator=stream("test", 1))
    x0[2, 4] = float("nan")
    with pytest.raises(NonFiniteStateError, match="1 trial\\(s\\) have a non-finite state in the initial states"):
        simulate(env, SwitchingFilter(NaNMember(), 1.0, env=env), x0)


def test_member_with_nan_weights_is_refused_naming_the_file(stage_files, tmp_path):
    good = stage_files.member(1)
    member = load_member(good)
    with torch.no_grad():
        next(member.critic.net.parameters())[0, :3] = float("nan")
    bad = tmp_path / "seed1.pt"
    save_member(bad, member, extra={k: v for k, v in read_checkpoint(good).items()
                                    if k in ("seed", "config", "selected_update")})
    with pytest.raises(MemberFileError, match=f"{bad}: the critic holds 3 non-finite.*--forcerun train"):
        load_member(bad)


def test_evaluation_cell_names_the_controller_of_a_nan_state(stage_files, tmp_path, monkeypatch):
    from hjcp.evaluate import cells as evaluation

    L = stage_files
    monkeypatch.setattr("hjcp.learn.member.DDPGMember.action", lambda self, x: torch.full((x.shape[0], 2), float("nan")))
    monkeypatch.setattr("hjcp.learn.member.DDPGMember.value", lambda self, x: torch.full(x.shape[:1], float("nan")))
    with pytest.raises(NonFiniteStateError, match="controller member1:"):
        evaluation.run_cell("member1", {1: L.member(1)}, {1: L.quantile(1, 0.06)}, trials=TrialSet.evaluation(0, 10),
                            alpha=0.06)


def test_a_controllers_evaluate_job_equals_its_cells_run_one_by_one_and_refuses_unpaired_files(stage_files,
                                                                                             tmp_path):
    """The job reads which alpha each declared file is at from its name (the results layout), so a file it was
    not given is no file it can read or write, and the alphas of its quantiles, cells and states must agree."""
    from hjcp.core.layout import Layout
    from hjcp.evaluate import cells as evaluation
    from hjcp.evaluate.controllers import load_controller
    from hjcp.evaluate.names import parse_controller
    from hjcp.pipeline.jobs import evaluate_controller_job

    L, out = stage_files, Layout(tmp_path / "results")
    name, alphas = "ensemble1-2_single", (0.06, 0.2)
    members = [L.member(s) for s in (1, 2)]
    quantiles = {a: [L.quantile(s, a) for s in (1, 2)] for a in alphas}
    cells, deployed = [out.cell(name, a) for a in alphas], [out.deployed(name, a) for a in alphas]
    options = {"trials": 30, "seed": 0, "env": None, "device": "cpu"}
    evaluate_controller_job(name, members, [q for a in alphas for q in quantiles[a]], cells, deployed=deployed,
                            **options)
    for alpha, pair, cell, states in zip(alphas, quantiles.values(), cells, deployed):
        # recording the rollout for the coverage audit changes none of the cell's bytes
        alone = evaluation.run_cell(name, dict(zip((1, 2), members)), dict(zip((1, 2), pair)),
                                    trials=TrialSet.evaluation(0, 30), alpha=alpha)
        io.write_csv(tmp_path / "alone.csv", alone)
        assert Path(cell).read_bytes() == (tmp_path / "alone.csv").read_bytes()
        # and its (b) states are those that the coverage module draws on the same trials, exactly
        spec = parse_controller(name)
        env, filt = load_controller(spec, dict(zip((1, 2), members)), dict(zip((1, 2), pair)), None, "cpu", alpha)
        x0 = TrialSet.evaluation(0, 30).initial_states(env)
        x_next, member, trial, step = deployment_states(env, filt, x0, stream(PICK_STREAM, 0))
        frame = pd.read_csv(states)
        read_x, seeds = deployment_from_frame(frame, env.state_dim)
        # (tiny members' filters may never release pi_nom; tests/evaluate/test_coverage.py has states to read)
        assert len(frame) == x_next.shape[0]
        assert torch.equal(read_x, x_next) and seeds == [(1, 2)[j] for j in member.tolist()]
        assert frame.trial.tolist() == trial.tolist() and frame.step.tolist() == step.tolist()
    every = [q for a in alphas for q in quantiles[a]]
    with pytest.raises(ValueError, match=r"cells covers alphas \[0.06\] but quantiles covers \[0.06, 0.2\]"):
        evaluate_controller_job(name, members, every, cells[:1], **options)
    with pytest.raises(ValueError, match=r"deployed covers alphas \[0.2\]"):
        evaluate_controller_job(name, members, every, cells, deployed=deployed[1:], **options)
    with pytest.raises(ValueError, match="2 members but 1 files"):
        evaluate_controller_job(name, members, quantiles[0.06][:1], cells[:1], **options)
    with pytest.raises(ValueError, match="one file per alpha expected"):
        evaluate_controller_job(name, members, every, cells + cells[:1], **options)
    with pytest.raises(ValueError, match="not a results file of any known kind"):
        evaluate_controller_job(name, members, every, [tmp_path / "a.csv", tmp_path / "b.csv"], **options)


# -- the CLI ------------------------------------------------------------------------------------

def _tiny_config(tmp_path, **train):
    """A config of tiny members for `hjcp train`, in the config's form (validation as one section)."""
    from hjcp.learn.config import VALIDATION_FIELDS

    fields = {**TINY, **train}
    section = {key: fields.pop(field) for key, field in VALIDATION_FIELDS.items() if field in fields}
    path = tmp_path / "config.yaml"
    path.write_text(yaml.safe_dump({"device": "cpu", "train": {**fields, "validation": section}}))
    return path


CLI_FAULTS = {
    "negative seed": (["--seed", "-1"], {}, "argument --seed: must be a non-negative integer"),
    "seed not a number": (["--seed", "one"], {}, "argument --seed"),
    "lr read as text by YAML": ([], {"critic_lr": "1e3"}, "critic_lr"),
    "unknown train key": ([], {"learning_rate": 0.1}, "learning_rate"),
    "out in a missing folder": (["--out", "{tmp}/nonexistent/dir/x.pt"], {}, "--out"),
    "out is a folder": (["--out", "{tmp}"], {}, "is a folder"),
    "out is not a .pt file": (["--out", "{tmp}/member.txt"], {}, "must end in .pt"),
    "missing config file": (["--config", "{tmp}/absent.yaml"], {}, "--config"),
}


def _train(args, capsys) -> tuple[int, str]:
    """`hjcp train ARGS` in this process (tests/pipeline/test_cli_grammar.py runs the installed command in its
    own): its status and its stderr."""
    from hjcp.pipeline.cli import main

    try:
        status = main(["train", *args])
    except SystemExit as exc:  # argparse's own refusal of a malformed flag
        status = exc.code
    return status, capsys.readouterr().err


@pytest.mark.parametrize("fault", sorted(CLI_FAULTS))
def test_cli_fault_names_the_flag_before_training(fault, tmp_path, capsys):
    extra, train_overrides, expected = CLI_FAULTS[fault]
    config = _tiny_config(tmp_path, **train_overrides)
    args = {"--seed": "1", "--config": str(config), "--out": str(tmp_path / "seed1.pt")}
    for flag, value in zip(extra[::2], extra[1::2]):
        args[flag] = value.format(tmp=tmp_path)
    start = time.perf_counter()
    status, err = _train([w for kv in args.items() for w in kv], capsys)
    assert status == 2, err
    assert expected in err and "Traceback" not in err, err
    assert not (tmp_path / "nonexistent").exists() and not list(tmp_path.glob("*.pt"))
    assert time.perf_counter() - start < 60  # it stopped at the check, not after a training run


def test_cli_divergence_is_reported_without_a_checkpoint(tmp_path, capsys):
    config = _tiny_config(tmp_path, critic_lr=1000.0)
    status, err = _train(["--seed", "1", "--config", str(config), "--out", str(tmp_path / "seed1.pt")], capsys)
    assert status == 1 and "training diverged" in err and "Traceback" not in err
    assert not (tmp_path / "seed1.pt").exists()


# -- files on disk --------------------------------------------------------------------------------

@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_outputs_respect_the_umask(tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        io.write_json(tmp_path / "x.json", {"a": 1})
    finally:
        os.umask(old)
    assert (tmp_path / "x.json").stat().st_mode & 0o777 == mode


def test_a_temporary_file_that_a_killed_writer_left_is_removed_by_the_next_write(tmp_path):
    """SIGKILL lets no writer remove its own temporary file; the next write of the same file does, and leaves
    another file's temporary alone."""
    from hjcp.core.files import atomic_write

    stale = tmp_path / ".alpha0.2.csv.x1rq6kr8.tmp"
    other = tmp_path / ".alpha0.06.csv.ab12cd34.tmp"
    for path in (stale, other):
        path.write_text("half a file")
    atomic_write(tmp_path / "alpha0.2.csv", lambda tmp: Path(tmp).write_text("whole\n"))
    assert sorted(p.name for p in tmp_path.iterdir()) == [other.name, "alpha0.2.csv"]
    assert (tmp_path / "alpha0.2.csv").read_text() == "whole\n"


# -- the workflow ---------------------------------------------------------------------------------

def _copy_run(smoke_run, dest: Path) -> Path:
    shutil.copytree(smoke_run, dest, symlinks=True)  # copy2 keeps the mtimes Snakemake compares
    return dest


def test_smoke_run_beside_a_real_run_touches_nothing_of_it(smoke_run):
    """The smoke fixture ran in a folder that already held a full run's files; they are unchanged."""
    from conftest import REAL_RUN_SENTINELS

    for relative, content in REAL_RUN_SENTINELS.items():
        assert (smoke_run / relative).read_bytes() == content
    written = {p.relative_to(smoke_run).parts[:2] for p in (smoke_run / "results").rglob("*") if p.is_file()}
    assert written == {("results", "smoke")} | {Path(r).parts[:2] for r in REAL_RUN_SENTINELS}


@pytest.mark.slow
def test_diverging_training_in_the_workflow_fails_without_a_member(tmp_path):
    work = copy_workflow(tmp_path)
    config = yaml.safe_load((ROOT / "tests/smoke.yaml").read_text())
    config["train"]["critic_lr"] = 1000.0
    (work / "smoke.yaml").write_text(yaml.safe_dump(config))
    target = f"{SMOKE_RESULTS}/members/seed1.pt"
    proc = snakemake("-c1", target, "--configfile", "smoke.yaml", cwd=work, check=False)
    assert proc.returncode != 0
    assert not (work / target).exists()
    log = (work / SMOKE_RESULTS / "logs/train/seed1.log").read_text()
    assert "member 1: training diverged at update" in log and " loss = " in log


def test_truncated_cell_stops_the_table_naming_the_file(smoke_run, tmp_path):
    work = _copy_run(smoke_run, tmp_path / "run")
    cell = work / SMOKE_RESULTS / "eval/cells/member1/alpha0.06.csv"
    _half(cell)
    proc = snakemake("-c1", f"{SMOKE_RESULTS}/tables/table1.md", "--configfile", "smoke.yaml", cwd=work,
                     check=False)
    assert proc.returncode != 0
    log = (work / SMOKE_RESULTS / "logs/tables/table1.log").read_text()
    assert f"{SMOKE_RESULTS}/eval/cells/member1/alpha0.06.csv" in log and "--forcerun evaluate" in log


def test_kill_during_evaluation_then_unlock_and_rerun_gives_the_same_bytes(smoke_run, tmp_path):
    work = _copy_run(smoke_run, tmp_path / "run")
    before = smoke_digests(work)
    # The members' cells (one per member and alpha) and Table 1 are deleted and Table 1 asked for, so the run
    # redoes the members' evaluate jobs and the table; the other cells stay, which keeps the rerun short without
    # weakening what it checks. (With Table 1 in place, Snakemake would leave the missing cells alone: what they
    # feed is up to date.)
    member_cells = sorted(c for c in (work / SMOKE_RESULTS / "eval/cells").glob("member*/alpha*.csv")
                          if c.parent.name[len("member"):].isdigit())  # Algorithm 1's, not a member in another mode
    assert len(member_cells) == len(SMOKE_SEEDS) * len(SMOKE_ALPHAS)
    for cell in member_cells + sorted((work / SMOKE_RESULTS / "tables").glob("table1.*")):
        cell.unlink()
    target = f"{SMOKE_RESULTS}/tables/table1.md"
    cmd = [sys.executable, "-m", "snakemake", "-c2", target, "--configfile", "smoke.yaml"]
    proc = subprocess.Popen(cmd, cwd=work, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    written = lambda: sum(cell.exists() for cell in member_cells)  # noqa: E731
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and written() < 3 and proc.poll() is None:
        time.sleep(0.05)
    assert proc.poll() is None, "the run ended before it could be killed"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert 0 < written() < len(member_cells)
    locked = snakemake("-c2", target, "--configfile", "smoke.yaml", cwd=work, check=False)
    assert locked.returncode != 0 and "unlock" in (locked.stdout + locked.stderr)
    snakemake("--unlock", "--configfile", "smoke.yaml", cwd=work)
    snakemake("-c2", target, "--configfile", "smoke.yaml", cwd=work)
    after = smoke_digests(work)
    assert after.keys() == before.keys()
    assert [k for k in before if before[k] != after[k]] == []
    assert not list((work / SMOKE_RESULTS).rglob("*.tmp"))  # a temporary file of a killed writer is gone too


def test_the_calibrate_job_takes_the_fresh_states_file_and_their_number_together(tmp_path):
    from hjcp.pipeline.jobs import calibrate_job

    with pytest.raises(ValueError, match="fresh_csv and n_fresh go together"):
        calibrate_job(tmp_path / "seed1.pt", tmp_path / "cal.csv", seed=1, n_cal=10, horizon=None, env={},
                      device="cpu", fresh_csv=tmp_path / "fresh.csv")
    assert not list(tmp_path.iterdir())  # refused before anything was read or written
