"""One grammar for every ``hjcp`` subcommand (hjcp.pipeline.arguments): a table of bad inputs, each answered by
one line on stderr that names what is wrong, exit status 2, no traceback, and nothing written."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from hjcp.pipeline.cli import main

from conftest import SMOKE

GOOD_Q = '{"alpha": 0.06, "q_hat": 1.5, "n_cal": 200, "seed": 1}'


@pytest.fixture
def scene(tmp_path, monkeypatch):
    """A folder with a good config and every kind of bad file, as the working directory."""
    shutil.copy(SMOKE, tmp_path / "config.yaml")
    (tmp_path / "misspelt.yaml").write_text((tmp_path / "config.yaml").read_text().replace("total_updates",
                                                                                           "total_update"))
    (tmp_path / "not_yaml.yaml").write_text("train: [1, 2\n")
    (tmp_path / "garbage.pt").write_bytes(bytes(range(256)) * 8)
    (tmp_path / "quantile.pt").write_text(GOOD_Q)  # a quantile file where a checkpoint belongs
    with zipfile.ZipFile(tmp_path / "foreign.pt", "w") as archive:  # a zip, but no torch checkpoint
        archive.writestr("data.txt", "hello")
    (tmp_path / "q.json").write_text(GOOD_Q)
    (tmp_path / "q_nan.json").write_text('{"alpha": 0.06, "q_hat": NaN}')
    (tmp_path / "q_text.json").write_text("q_hat = 1.5\n")
    (tmp_path / "cal_bad.csv").write_text("trial;score\n1;2\n")
    (tmp_path / "folder").mkdir()
    monkeypatch.chdir(tmp_path)
    return tmp_path


CONFIG = ["--config", "config.yaml"]
EVALUATE = ["--controller", "member1", "--members", "garbage.pt", "--quantiles", "q.json", "--alpha", "0.06"]

# name -> (argv, words the one line must hold)
BAD_INPUTS = {
    # hjcp train
    "train: negative seed": (["train", "--seed", "-1", *CONFIG, "--out", "m.pt"], ["--seed", "non-negative"]),
    "train: seed not a number": (["train", "--seed", "one", *CONFIG, "--out", "m.pt"], ["--seed"]),
    "train: out is a folder": (["train", "--seed", "1", *CONFIG, "--out", "folder"], ["--out", "is a folder"]),
    "train: out not .pt": (["train", "--seed", "1", *CONFIG, "--out", "m.txt"], ["--out", ".pt"]),
    "train: out in a missing folder": (["train", "--seed", "1", *CONFIG, "--out", "nowhere/m.pt"],
                                       ["--out", "does not exist"]),
    "train: missing config": (["train", "--seed", "1", "--config", "absent.yaml", "--out", "m.pt"],
                              ["--config", "no such config file"]),
    "train: config not YAML": (["train", "--seed", "1", "--config", "not_yaml.yaml", "--out", "m.pt"],
                               ["--config", "not valid YAML"]),
    "train: misspelt config key": (["train", "--seed", "1", "--config", "misspelt.yaml", "--out", "m.pt"],
                                   ["total_update", "total_updates"]),
    # hjcp calibrate
    "calibrate: missing member": (["calibrate", "--member", "absent.pt", "--seed", "1", *CONFIG, "--out", "c.csv"],
                                  ["--member", "no such file"]),
    "calibrate: garbage checkpoint": (["calibrate", "--member", "garbage.pt", "--seed", "1", *CONFIG,
                                       "--out", "c.csv"], ["garbage.pt", "not an hjcp member checkpoint", "hjcp train --out garbage.pt"]),
    "calibrate: a quantile file as checkpoint": (["calibrate", "--member", "quantile.pt", "--seed", "1", *CONFIG,
                                                  "--out", "c.csv"], ["quantile.pt", "not an hjcp member"]),
    "calibrate: a foreign zip as checkpoint": (["calibrate", "--member", "foreign.pt", "--seed", "1", *CONFIG,
                                                "--out", "c.csv"], ["foreign.pt", "checkpoint"]),
    "calibrate: member not .pt": (["calibrate", "--member", "q.json", "--seed", "1", *CONFIG, "--out", "c.csv"],
                                  ["--member", ".pt"]),
    "calibrate: out not .csv": (["calibrate", "--member", "garbage.pt", "--seed", "1", *CONFIG, "--out", "c.json"],
                                ["--out", ".csv"]),
    # hjcp quantile
    "quantile: alpha 0": (["quantile", "--calibration", "cal_bad.csv", "--seed", "1", "--alpha", "0", *CONFIG,
                           "--out", "q1.json"], ["--alpha", "(0, 1)"]),
    "quantile: alpha above 1": (["quantile", "--calibration", "cal_bad.csv", "--seed", "1", "--alpha", "1.5",
                                 *CONFIG, "--out", "q1.json"], ["--alpha", "(0, 1)"]),
    "quantile: alpha NaN": (["quantile", "--calibration", "cal_bad.csv", "--seed", "1", "--alpha", "nan", *CONFIG,
                             "--out", "q1.json"], ["--alpha"]),
    "quantile: missing calibration": (["quantile", "--calibration", "absent.csv", "--seed", "1", "--alpha", "0.06",
                                       *CONFIG, "--out", "q1.json"], ["--calibration", "no such file"]),
    "quantile: corrupt calibration": (["quantile", "--calibration", "cal_bad.csv", "--seed", "1", "--alpha", "0.06",
                                       *CONFIG, "--out", "q1.json"], ["cal_bad.csv"]),
    "quantile: out not .json": (["quantile", "--calibration", "cal_bad.csv", "--seed", "1", "--alpha", "0.06",
                                 *CONFIG, "--out", "q1.csv"], ["--out", ".json"]),
    # hjcp evaluate and certify
    "evaluate: nominal at alpha -1": (["evaluate", "--controller", "nominal", "--alpha", "-1", *CONFIG,
                                       "--out", "cell.csv"], ["--alpha", "(0, 1)"]),
    "evaluate: alpha 2": ([*["evaluate", *EVALUATE[:-1]], "2", *CONFIG, "--out", "cell.csv"], ["--alpha"]),
    "evaluate: unknown controller": (["evaluate", "--controller", "memberX", *CONFIG, "--out", "cell.csv"],
                                     ["--controller"]),
    "evaluate: too few members": (["evaluate", "--controller", "ensemble1-2_single", "--members", "garbage.pt",
                                   "--quantiles", "q.json", "--alpha", "0.06", *CONFIG, "--out", "cell.csv"],
                                  ["--members and --quantiles", "2 member(s)"]),
    "evaluate: garbage checkpoint": (["evaluate", *EVALUATE, *CONFIG, "--out", "cell.csv"],
                                     ["garbage.pt", "not an hjcp member checkpoint", "hjcp train --out garbage.pt"]),
    "evaluate: missing quantile file": (["evaluate", "--controller", "member1", "--members", "garbage.pt",
                                         "--quantiles", "absent.json", "--alpha", "0.06", *CONFIG,
                                         "--out", "cell.csv"], ["--quantiles", "no such file"]),
    "evaluate: misspelt config": (["evaluate", *EVALUATE, "--config", "misspelt.yaml", "--out", "cell.csv"],
                                  ["total_update"]),
    "certify: alpha 0": (["certify", *EVALUATE[:-1], "0", *CONFIG, "--out", "cert.csv"], ["--alpha"]),
    "certify: foreign zip checkpoint": (["certify", "--controller", "member1", "--members", "foreign.pt",
                                         "--quantiles", "q.json", "--alpha", "0.06", *CONFIG, "--out", "cert.csv"],
                                        ["foreign.pt"]),
    "certify: out is a folder": (["certify", *EVALUATE, *CONFIG, "--out", "folder"], ["--out", "is a folder"]),
    # hjcp compare
    "compare: missing run": (["compare", "absent", "folder"], ["absent", "no such folder"]),
    "compare: a folder that is no run": (["compare", "folder", "folder"], ["no tables/table1.csv"]),
    # hjcp quality (hjcp probe quality)
    "quality: missing member": (["quality", "--members", "absent.pt"], ["--members", "no such file"]),
    "quality: no members and no training": (["quality", "--trials", "10"], ["--members"]),
    "quality: zero trials": (["quality", "--members", "garbage.pt", "--trials", "0"], ["--trials", "positive"]),
    "quality: training recipe not JSON": (["quality", "--train", "{hidden", "--seeds", "1"], ["--train", "JSON"]),
    "quality: unknown training field": (["quality", "--train", '{"learning_rate": 1}', "--seeds", "1"],
                                        ["--train", "learning_rate"]),
    "quality: garbage checkpoint": (["quality", "--members", "garbage.pt"], ["garbage.pt"]),
    "quality: max violation 1": (["quality", "--members", "garbage.pt", "--max-violation", "1"],
                                 ["--max-violation"]),
    "probe quality: out is a folder": (["probe", "quality", "--members", "garbage.pt", "--out", "folder"],
                                       ["--out", "is a folder"]),
    "probe quality: members with training": (["probe", "quality", "--members", "garbage.pt", "--train", "{}"],
                                             ["--train", "--members"]),
    # hjcp bench
    "bench rollout: negative trials": (["bench", "rollout", "--trials", "-5"], ["--trials", "positive"]),
    "bench rollout: switch share 2": (["bench", "rollout", "--switch-share", "2"], ["--switch-share", "(0, 1)"]),
    "bench rollout: unknown strategy": (["bench", "rollout", "--strategy", "any"], ["--strategy"]),
    "bench rollout: empty ensemble": (["bench", "rollout", "--ensemble-size", "0"], ["--ensemble-size"]),
    "bench ddpg: zero updates": (["bench", "ddpg", "--updates", "0"], ["--updates"]),
    "bench ddpg: batch not a number": (["bench", "ddpg", "--batch-size", "big"], ["--batch-size"]),
    "bench train: missing config": (["bench", "train", "--config", "absent.yaml"], ["--config", "no such file"]),
    "bench train: misspelt config key": (["bench", "train", "--config", "misspelt.yaml"], ["total_update"]),
    "bench train: zero threads": (["bench", "train", "--threads", "0"], ["--threads"]),
    "bench: no subcommand": (["bench"], ["command"]),
    # hjcp probe
    "probe nominal: zero trials": (["probe", "nominal", "--trials", "0"], ["--trials"]),
    "probe failures: alpha 1": (["probe", "failures", "--members", "garbage.pt", "--alpha", "1"], ["--alpha"]),
    "probe failures: missing member": (["probe", "failures", "--members", "absent.pt"], ["--members"]),
    "probe failures: garbage checkpoint": (["probe", "failures", "--members", "garbage.pt"], ["garbage.pt"]),
    "probe failures: zero window": (["probe", "failures", "--members", "garbage.pt", "--window", "0"],
                                    ["--window"]),
    "probe actor-gap: near 0": (["probe", "actor-gap", "--members", "garbage.pt", "--near", "0"], ["--near"]),
    "probe actor-gap: a folder as member": (["probe", "actor-gap", "--members", "folder"], ["--members", "folder"]),
    "probe time-to-quality: target 1.5": (["probe", "time-to-quality", "--target", "1.5"], ["--target"]),
    "probe time-to-quality: zero cap": (["probe", "time-to-quality", "--cap", "0"], ["--cap"]),
    "probe time-to-quality: recipe a list": (["probe", "time-to-quality", "--train", "[1]", "--hjcp-only"],
                                             ["--train"]),
    "probe: unknown subcommand": (["probe", "everything"], ["everything"]),
    # hjcp diagnostics
    "diagnostics myopia: gamma 1": (["diagnostics", "myopia", "--member", "garbage.pt", "--gammas", "0.9", "1"],
                                    ["--gammas", "(0, 1)"]),
    "diagnostics myopia: negative threshold": (["diagnostics", "myopia", "--member", "garbage.pt", "--q", "-1"],
                                               ["--q"]),
    "diagnostics myopia: garbage checkpoint": (["diagnostics", "myopia", "--member", "garbage.pt"], ["garbage.pt"]),
    "diagnostics timeouts: unknown starts": (["diagnostics", "timeouts", "--member", "garbage.pt", "--starts", "x"],
                                             ["--starts"]),
    "diagnostics timeouts: zero trials": (["diagnostics", "timeouts", "--member", "garbage.pt", "--trials", "0"],
                                          ["--trials"]),
    "diagnostics timeouts: no member": (["diagnostics", "timeouts"], ["--member"]),
    # hjcp itself
    "unknown command": (["simulate"], ["simulate"]),
}


def _tree(root: Path) -> dict:
    return {str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns) for p in sorted(root.rglob("*"))}


def _run(argv) -> int:
    try:
        return main(argv)
    except SystemExit as exc:  # argparse's own exit, after its one line
        return exc.code


def test_the_table_is_large_and_reaches_every_subcommand():
    from hjcp.pipeline.cli import BENCH_COMMANDS, PROBE_COMMANDS, parser

    reached = {tuple(argv[:2]) if argv[0] in ("bench", "probe", "diagnostics") else argv[0]
               for argv, _ in BAD_INPUTS.values()}
    top = [a for a in parser()._subparsers._group_actions[0].choices]
    missing = [c for c in top if c not in ("bench", "probe", "diagnostics") and c not in reached]
    missing += [f"bench {c}" for c in BENCH_COMMANDS if ("bench", c) not in reached]
    missing += [f"probe {c}" for c in PROBE_COMMANDS if ("probe", c) not in reached]
    missing += [f"diagnostics {c}" for c in ("myopia", "timeouts") if ("diagnostics", c) not in reached]
    assert not missing and len(BAD_INPUTS) >= 40


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_a_bad_input_is_one_line_status_2_and_writes_nothing(case, scene, capsys):
    argv, words = BAD_INPUTS[case]
    before = _tree(scene)
    status = _run(argv)
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert status == 2, (status, captured.err)
    assert len(lines) == 1 and "Traceback" not in captured.err, captured.err
    for word in words:
        assert word in lines[0], (word, lines[0])
    assert captured.out == ""
    assert _tree(scene) == before


@pytest.mark.parametrize("case", ["evaluate: alpha 2", "diagnostics myopia: garbage checkpoint"])
def test_the_installed_command_answers_the_same_in_its_own_process(case, scene):
    argv, words = BAD_INPUTS[case]
    proc = subprocess.run([sys.executable, "-m", "hjcp", *argv], capture_output=True, text=True, cwd=scene)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and all(w in proc.stderr for w in words), proc.stderr
