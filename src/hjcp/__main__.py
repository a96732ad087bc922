"""``python -m hjcp train --seed S --config CONFIG --out PATH``."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from hjcp.config import ConfigError, load_config, resolve_device, validate_config


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {value}")
    return value


def writable_file(flag: str, path: str | os.PathLike) -> Path:
    """``path`` as a file that can be written: not a folder, in an existing folder we may write to."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{flag} {path}: is a folder; give a file path")
    parent = path.parent
    if not parent.is_dir():
        raise ConfigError(f"{flag} {path}: the folder {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ConfigError(f"{flag} {path}: the folder {parent} is not writable")
    return path


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m hjcp")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("train", help="train one ensemble member")
    p.add_argument("--seed", type=_seed, required=True)
    p.add_argument("--config", required=True,
                   help="YAML config, checked against the workflow's schema; its 'train' and 'env' sections are read")
    p.add_argument("--out", required=True, help="checkpoint path (.pt) in an existing folder")
    p.add_argument("--csv", help="training log (default: next to --out, as .train.csv)")
    args = parser.parse_args(argv)
    try:
        out = writable_file("--out", args.out)
        if out.suffix != ".pt":
            raise ConfigError(f"--out {out}: a member checkpoint ends in .pt")
        csv = writable_file("--csv", args.csv) if args.csv else None
        try:
            raw = load_config(args.config)
        except ConfigError as exc:
            raise ConfigError(f"--config {exc}") from None
        config = validate_config(raw, f"--config {args.config}")
        train_cfg = dict(config["train"])
        from hjcp.ddpg import DDPGConfig

        DDPGConfig.from_dict(train_cfg)  # fails here, naming the key, not after training
        train_cfg["device"] = resolve_device(config["device"])
    except ConfigError as exc:
        print(f"hjcp train: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f"hjcp train: --config {args.config}: {exc}", file=sys.stderr)
        return 2
    from hjcp.ddpg import TrainingDivergedError
    from hjcp.training import train_member

    try:
        train_member(args.seed, train_cfg, out, csv=csv, env_options=config["env"])
    except TrainingDivergedError as exc:
        print(f"hjcp train: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
