"""The argument grammar that every ``hjcp`` subcommand shares, bench, probe and diagnostics included.

- ``--member FILE`` is one member checkpoint, ``--members FILE ...`` several, always files (a shell glob such
  as ``results/members/seed*.pt`` gives them). A member's seed is read from its checkpoint.
- ``--out FILE`` is a command's output; a second output is ``--out-<what>``.
- ``--alpha`` and every other probability (epsilon, delta, gamma) lie in (0, 1); counts are positive
  integers, seeds non-negative ones.

A bad value gets one line that names the flag, on stderr, and exit status 2, before any work or any file
written. So does a file that cannot be read: a corrupt checkpoint, quantile or calibration file.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

from hjcp.core.schema import ConfigError


class UsageError(ConfigError):
    """An argument that cannot be used; the message names the flag."""


class Parser(argparse.ArgumentParser):
    """argparse, with its errors as one line: the command, the problem, and where the help is."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: {message} (see {self.prog} --help)\n")


def _number(text: str, kind, what: str):
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}") from None
    if isinstance(value, float) and not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}")
    return value


def seed(text: str) -> int:
    value = _number(text, int, "a non-negative integer")
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {value}")
    return value


def count(text: str) -> int:
    """A positive integer: trials, states, updates, repeats, threads."""
    value = _number(text, int, "a positive integer")
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {value}")
    return value


def probability(text: str) -> float:
    """A level strictly inside (0, 1): alpha, epsilon, delta, a discount."""
    value = _number(text, float, "a number in (0, 1)")
    if not 0 < value < 1:
        raise argparse.ArgumentTypeError(f"must lie in (0, 1), got {value:g}")
    return value


def non_negative(text: str) -> float:
    """A finite number >= 0: a switching threshold, a distance."""
    value = _number(text, float, "a finite number >= 0")
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value:g}")
    return value


def positive(text: str) -> float:
    value = _number(text, float, "a finite number > 0")
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {value:g}")
    return value


def existing_file(text: str) -> Path:
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{path} is a folder; give a file")
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"{path}: no such file")
    return path


def member_file(text: str) -> Path:
    path = existing_file(text)
    if path.suffix != ".pt":
        raise argparse.ArgumentTypeError(f"{path}: a member checkpoint ends in .pt")
    return path


def existing_folder(text: str) -> Path:
    path = Path(text)
    if not path.is_dir():
        raise argparse.ArgumentTypeError(f"{path}: no such folder")
    return path


def writable_file(flag: str, path: str | os.PathLike, suffix: str | None = None) -> Path:
    """``path`` as a file that can be written: not a folder, in an existing folder we may write to."""
    path = Path(path)
    if path.is_dir():
        raise UsageError(f"{flag} {path}: is a folder; give a file path")
    _writable_parent(flag, path, path.parent)
    if suffix is not None and path.suffix != suffix:
        raise UsageError(f"{flag} {path}: must end in {suffix}")
    return path


def writable_folder(flag: str, path: str | os.PathLike) -> Path:
    """A folder to write into: it exists, or its parent does (it is made when the first file is written)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise UsageError(f"{flag} {path}: is a file; give a folder")
    _writable_parent(flag, path, path if path.is_dir() else path.parent)
    return path


def _writable_parent(flag: str, path: Path, parent: Path) -> None:
    """The folder that ``path`` of ``flag`` is written into exists and may be written to."""
    if not parent.is_dir():
        raise UsageError(f"{flag} {path}: the folder {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UsageError(f"{flag} {path}: the folder {parent} is not writable")


def add_member(parser: argparse.ArgumentParser, required: bool = True) -> None:
    parser.add_argument("--member", type=member_file, required=required, help="member checkpoint (.pt)")


def add_members(parser: argparse.ArgumentParser, required: bool = True, helptext: str | None = None) -> None:
    parser.add_argument("--members", type=member_file, nargs="+", required=required, metavar="FILE",
                        help=helptext or "member checkpoints (.pt), e.g. results/members/seed*.pt")


def add_config(parser: argparse.ArgumentParser, read: str) -> None:
    parser.add_argument("--config", nargs="+", metavar="FILE", required=True,
                        help="YAML config(s), checked against the workflow's schema; a later file is laid over the "
                        "earlier ones, as `snakemake --configfile F` lays F over config.yaml (so `--config "
                        f"config.yaml F` gives the workflow's bytes); its {read}")


def read_config(paths) -> dict:
    """The configs of ``--config``, each later one over the earlier ones as ``snakemake --configfile`` lays
    a config over config.yaml, then checked against the workflow's schema."""
    from snakemake.utils import update_config

    from hjcp.pipeline.config import load_config
    from hjcp.pipeline.config_checks import validate_config

    merged: dict = {}
    for path in paths:
        try:
            update_config(merged, load_config(path))
        except ConfigError as exc:
            raise ConfigError(f"--config {exc}") from None
    return validate_config(merged, "--config " + " + ".join(map(str, paths)))


def checked_recipe(config: dict, paths) -> dict:
    """The training recipe of ``config`` (read from ``--config paths``), checked field by field against
    DDPGConfig before any training, so that a bad one is named now and not after the run."""
    from hjcp.learn.config import DDPGConfig
    from hjcp.pipeline.config import training_recipe

    recipe = training_recipe(config)
    try:
        DDPGConfig.from_dict(recipe)
    except ValueError as exc:
        raise ConfigError(f"--config {' + '.join(map(str, paths))}: {exc}") from None
    return recipe


def add_threads(parser: argparse.ArgumentParser, default: int | None = None) -> None:
    parser.add_argument("--threads", type=count, default=default,
                        help="torch threads (default: " + (str(default) if default else "torch's own") + ")")


def distinct(flag: str, values) -> list:
    values = list(values)
    twice = sorted({v for v in values if values.count(v) > 1}, key=str)
    if twice:
        raise UsageError(f"{flag}: {', '.join(map(str, twice))} given twice")
    return values


# What a command can meet in a file it reads; each names the file and the fix.
def readable_errors() -> tuple[type[Exception], ...]:
    from hjcp.artifacts import ArtifactError
    from hjcp.learn.member import MemberFileError

    return ConfigError, ArtifactError, MemberFileError


def run_command(parser: argparse.ArgumentParser, argv=None) -> int:
    """Parse ``argv`` and run the subcommand it names; a bad argument or file is one line and status 2."""
    args = parser.parse_args(argv)
    try:
        result = args.run(args)
    except readable_errors() as exc:
        print(f"{parser.prog} {args.command}: {exc}", file=sys.stderr)
        return 2
    return 0 if result is None else int(result)
