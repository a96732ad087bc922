"""The ``hjcp`` command: ``hjcp train | calibrate | evaluate | certify | quality | bench | probe | diagnostics``.

``train``, ``calibrate``, ``evaluate`` and ``certify`` run one workflow job by
hand, reading the same validated config; ``bench``, ``probe`` (and its
``quality``) and ``diagnostics`` hand their arguments to ``hjcp.lab.bench``,
``hjcp.lab.probes`` and ``hjcp.lab.diagnostics``. Every error names the flag it is about.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from hjcp.core.schema import ConfigError
from hjcp.pipeline.config import checkpoint_selection, load_config, training_recipe
from hjcp.core.device import resolve_device
from hjcp.pipeline.config_checks import validate_config

# hjcp.lab.bench's subcommands, spelled here so that --help does not import torch (a test keeps them equal).
BENCH_COMMANDS = ("rollout", "ddpg", "train")
PROBE_COMMANDS = ("nominal", "quality", "failures", "actor-gap", "time-to-quality")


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


def _config(path: str) -> dict:
    try:
        raw = load_config(path)
    except ConfigError as exc:
        raise ConfigError(f"--config {exc}") from None
    return validate_config(raw, f"--config {path}")


def _existing(flag: str, paths):
    for path in paths:
        if not Path(path).is_file():
            raise ConfigError(f"{flag} {path}: no such file")
    return list(paths)


def _train(args) -> int:
    out = writable_file("--out", args.out)
    if out.suffix != ".pt":
        raise ConfigError(f"--out {out}: a member checkpoint ends in .pt")
    csv = writable_file("--csv", args.csv) if args.csv else None
    config = _config(args.config)
    train_cfg = training_recipe(config)
    from hjcp.learn.config import DDPGConfig
    from hjcp.learn.guard import TrainingDivergedError

    try:
        DDPGConfig.from_dict(train_cfg)  # fails here, naming the key, not after training
    except ValueError as exc:
        raise ConfigError(f"--config {args.config}: {exc}") from None
    train_cfg["device"] = resolve_device(config["device"])
    from hjcp.core.device import pin_torch
    from hjcp.pipeline.train_member import train_member

    pin_torch()
    try:
        train_member(args.seed, train_cfg, out, csv=csv, env_options=config["env"],
                     selection=checkpoint_selection(config))
    except TrainingDivergedError as exc:
        print(f"hjcp train: {exc}", file=sys.stderr)
        return 1
    return 0


def _calibrate(args) -> int:
    out = writable_file("--out", args.out)
    (member,) = _existing("--member", [args.member])
    config = _config(args.config)
    from hjcp.core.device import pin_torch
    from hjcp.pipeline.jobs import calibrate_job

    pin_torch()
    calibrate_job(member, out, seed=args.seed, n_cal=config["calibration"]["n_cal"],
                  horizon=config["calibration"]["horizon"], env=config["env"], device=config["device"])
    return 0


def _policy(args):
    from hjcp.evaluate.names import parse_controller

    try:
        spec = parse_controller(args.controller)
    except ValueError as exc:
        raise ConfigError(f"--controller: {exc}") from None
    seeds = spec.members
    members = _existing("--members", args.members or [])
    quantiles = _existing("--quantiles", args.quantiles or [])
    n_quantiles = len(seeds) if spec.quantiles_per_member else 1
    if len(members) != len(seeds) or len(quantiles) != n_quantiles:
        raise ConfigError(f"--members and --quantiles: {args.controller} needs {len(seeds)} member(s) in the order "
                          f"of its seeds {list(seeds)} and {n_quantiles} quantile file(s); got {len(members)} and "
                          f"{len(quantiles)}")
    return members, quantiles


def _evaluate(args) -> int:
    out = writable_file("--out", args.out)
    members, quantiles = _policy(args)
    config = _config(args.config)
    from hjcp.core.device import pin_torch
    from hjcp.pipeline.jobs import evaluate_job

    pin_torch()
    evaluate_job(args.controller, members, quantiles, out, alpha=args.alpha, trials=config["evaluation"]["trials"],
                 seed=config["evaluation"]["seed"], env=config["env"], device=config["device"])
    return 0


def _certify(args) -> int:
    out = writable_file("--out", args.out)
    members, quantiles = _policy(args)
    config = _config(args.config)
    from hjcp.core.device import pin_torch
    from hjcp.pipeline.jobs import certify_job

    pin_torch()
    c = config["certify"]
    certify_job(args.controller, members, quantiles, out, alpha=args.alpha, n_cert=c["n_cert"], delta=c["delta"],
                seed=c["seed"], env=config["env"], device=config["device"])
    return 0


def _passthrough(module: str, prefix: tuple[str, ...] = ()):
    def run(args) -> int:
        import importlib

        importlib.import_module(module).main([*prefix, *args.rest])
        return 0
    return run


def parser() -> argparse.ArgumentParser:
    from hjcp import __version__

    top = argparse.ArgumentParser(prog="hjcp", description=__doc__.split("\n\n")[0])
    top.add_argument("--version", action="version", version=f"hjcp {__version__}")
    sub = top.add_subparsers(dest="command", required=True, metavar="COMMAND")
    p = sub.add_parser("train", help="train one ensemble member")
    p.add_argument("--seed", type=_seed, required=True)
    p.add_argument("--config", required=True,
                   help="YAML config, checked against the workflow's schema; its 'train' and 'env' sections are read")
    p.add_argument("--out", required=True, help="checkpoint path (.pt) in an existing folder")
    p.add_argument("--csv", help="training log (default: next to --out, as .train.csv)")
    p.set_defaults(run=_train)
    c = sub.add_parser("calibrate", help="Phase 1 calibration table of one member (the workflow's calibrate job)")
    c.add_argument("--member", required=True, help="member checkpoint (.pt)")
    c.add_argument("--seed", type=_seed, required=True, help="the member's seed: names its calibration streams")
    c.add_argument("--config", required=True, help="YAML config; its 'calibration' and 'env' sections are read")
    c.add_argument("--out", required=True, help="calibration CSV")
    c.set_defaults(run=_calibrate)
    for name, helptext, run in (("evaluate", "one evaluation cell: per-trial outcomes of a controller", _evaluate),
                                ("certify", "Phase 2 certificates of a controller for the config's N_cert", _certify)):
        e = sub.add_parser(name, help=helptext)
        e.add_argument("--controller", required=True,
                       help="nominal, member<S>, ensemble<subset>_<strategy> or ensemble<subset>_<strategy>_<mode>")
        e.add_argument("--members", nargs="*", help="member checkpoints, in the order of the controller's seeds")
        e.add_argument("--quantiles", nargs="*", help="per-alpha quantile files (JSON), in the same order; "
                       "for an ensemble in a mode other than per_member, its one file at that alpha")
        e.add_argument("--alpha", type=float, default=None, help="the quantiles' alpha (recorded, and checked)")
        e.add_argument("--config", required=True, help="YAML config; its 'evaluation' or 'certify' section is read")
        e.add_argument("--out", required=True, help="output CSV")
        e.set_defaults(run=run)
    # Listed for --help; main() hands their arguments to their own parsers.
    for name, helptext in (
            ("quality", "members judged on their alpha curve (hjcp probe quality)"),
            ("bench", "performance benchmarks: " + ", ".join(BENCH_COMMANDS)),
            ("probe", "research probes: " + ", ".join(PROBE_COMMANDS)),
            ("diagnostics", "diagnostics of a member: myopia, timeouts")):
        sub.add_parser(name, help=helptext, add_help=False)
    return top


PASSTHROUGH = {"quality": ("hjcp.lab.probes", ("quality",)), "bench": ("hjcp.lab.bench", ()),
               "probe": ("hjcp.lab.probes", ()),
               "diagnostics": ("hjcp.lab.diagnostics", ())}


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in PASSTHROUGH:  # their own parsers take every argument, --help included
        module, prefix = PASSTHROUGH[argv[0]]
        return _passthrough(module, prefix)(argparse.Namespace(rest=argv[1:]))
    args = parser().parse_args(argv)
    try:
        return args.run(args)
    except ConfigError as exc:
        print(f"hjcp {args.command}: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
