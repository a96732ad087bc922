"""``python -m hjcp train --seed S --config CONFIG --out PATH``."""

from __future__ import annotations

import argparse
import sys

from hjcp.config import ConfigError, load_config, resolve_device
from hjcp.training import train_member


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m hjcp")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("train", help="train one ensemble member")
    p.add_argument("--seed", type=int, required=True)
    p.add_argument("--config", required=True, help="YAML config; its 'train' and 'env' sections are read")
    p.add_argument("--out", required=True, help="checkpoint path (.pt)")
    p.add_argument("--csv", help="training log (default: next to --out, as .train.csv)")
    args = parser.parse_args(argv)
    try:
        config = load_config(args.config)
        train_cfg = dict(config.get("train") or {})
        train_cfg["device"] = resolve_device(config.get("device", train_cfg.get("device")))
        train_member(args.seed, train_cfg, args.out, csv=args.csv, env_options=config.get("env"))
    except (ConfigError, ValueError) as exc:
        print(f"hjcp train: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
