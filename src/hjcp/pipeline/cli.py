"""The ``hjcp`` command: ``hjcp train | calibrate | quantile | evaluate | certify | quality | bench | probe |
diagnostics``.

``train``, ``calibrate``, ``quantile``, ``evaluate`` and ``certify`` run one workflow job by hand, reading the
same validated config, and write the same bytes as the workflow's job; ``bench``, ``probe`` (and its
``quality``) and ``diagnostics`` hand their arguments to ``hjcp.lab.bench``, ``hjcp.lab.probes`` and
``hjcp.lab.diagnostics``. All share one grammar (``hjcp.pipeline.arguments``): every bad value is one line
that names its flag, with exit status 2.
"""

from __future__ import annotations

import argparse
import sys

from hjcp.pipeline.arguments import (Parser, UsageError, add_config, add_member, add_members, checked_recipe,
                                     existing_file, existing_folder, probability, read_config, run_command, seed, writable_file)
from hjcp.pipeline.config import checkpoint_selection
from hjcp.core.device import resolve_device

# hjcp.lab.bench's subcommands, spelled here so that --help does not import torch (a test keeps them equal).
BENCH_COMMANDS = ("rollout", "ddpg", "train")
PROBE_COMMANDS = ("nominal", "quality", "failures", "actor-gap", "time-to-quality")


def _train(args) -> int:
    out = writable_file("--out", args.out, ".pt")
    csv = writable_file("--out-log", args.out_log, ".csv") if args.out_log else None
    config = read_config(args.config)
    train_cfg = checked_recipe(config, args.config)
    from hjcp.learn.guard import TrainingDivergedError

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
    out = writable_file("--out", args.out, ".csv")
    config = read_config(args.config)
    from hjcp.core.device import pin_torch
    from hjcp.learn.member import read_checkpoint
    from hjcp.pipeline.jobs import calibrate_job

    read_checkpoint(args.member)  # a corrupt file is named before any work
    pin_torch()
    calibrate_job(args.member, out, seed=args.seed, n_cal=config["calibration"]["n_cal"],
                  horizon=config["calibration"]["horizon"], env=config["env"], device=config["device"])
    return 0


def _quantile(args) -> int:
    out = writable_file("--out", args.out, ".json")
    config = read_config(args.config)
    from hjcp.pipeline.jobs import quantile_job

    quantile_job(args.calibration, out, seed=args.seed, alpha=args.alpha, n_cal=config["calibration"]["n_cal"])
    return 0


def _policy(args):
    from hjcp.evaluate.names import parse_controller

    try:
        spec = parse_controller(args.controller)
    except ValueError as exc:
        raise UsageError(f"--controller: {exc}") from None
    seeds = spec.members
    members = list(args.members or [])
    quantiles = list(args.quantiles or [])
    n_quantiles = len(seeds) if spec.quantiles_per_member else 1
    if len(members) != len(seeds) or len(quantiles) != n_quantiles:
        raise UsageError(f"--members and --quantiles: {args.controller} needs {len(seeds)} member(s) in the order "
                         f"of its seeds {list(seeds)} and {n_quantiles} quantile file(s); got {len(members)} and "
                         f"{len(quantiles)}")
    return members, quantiles


def _readable(controller: str, members, quantiles, alpha) -> None:
    """Every member and quantile file read once before any work, so that a corrupt one is named first."""
    from hjcp.artifacts import read_ensemble_quantiles, read_quantile
    from hjcp.evaluate.names import parse_controller
    from hjcp.learn.member import read_checkpoint

    for path in members:
        read_checkpoint(path)
    spec = parse_controller(controller)
    if alpha is None and quantiles:
        raise UsageError(f"--alpha: {controller} reads quantile files, so give the alpha they were computed at")
    for path in quantiles:
        if spec.quantiles_per_member:
            read_quantile(path, alpha)
        else:
            read_ensemble_quantiles(path, alpha, spec.members, spec.mode)


def _evaluate(args) -> int:
    out = writable_file("--out", args.out, ".csv")
    members, quantiles = _policy(args)
    config = read_config(args.config)
    _readable(args.controller, members, quantiles, args.alpha)
    from hjcp.core.device import pin_torch
    from hjcp.pipeline.jobs import evaluate_job

    pin_torch()
    evaluate_job(args.controller, members, quantiles, out, alpha=args.alpha, trials=config["evaluation"]["trials"],
                 seed=config["evaluation"]["seed"], env=config["env"], device=config["device"])
    return 0


def _certify(args) -> int:
    out = writable_file("--out", args.out, ".csv")
    members, quantiles = _policy(args)
    config = read_config(args.config)
    _readable(args.controller, members, quantiles, args.alpha)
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

        return importlib.import_module(module).main([*prefix, *args.rest])
    return run


def _compare(args) -> int:
    from hjcp.report.compare import compare, compare_job, compare_markdown

    try:
        table = compare(args.results, args.reference)
        if args.out:
            compare_job(args.results, args.reference, args.out)
    except (OSError, ValueError, KeyError) as exc:  # a folder that is no finished run, a table missing a column
        raise UsageError(str(exc)) from exc
    print(compare_markdown(table, str(args.results), str(args.reference)), end="")


def parser() -> argparse.ArgumentParser:
    from hjcp import __version__

    top = Parser(prog="hjcp", description=__doc__.split("\n\n")[0])
    top.add_argument("--version", action="version", version=f"hjcp {__version__}")
    sub = top.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=Parser)
    p = sub.add_parser("train", help="train one ensemble member")
    p.add_argument("--seed", type=seed, required=True)
    add_config(p, "'train', 'recipes' and 'env' are read")
    p.add_argument("--out", required=True, help="checkpoint path (.pt) in an existing folder")
    p.add_argument("--out-log", help="training log, .csv (default: beside --out, as seed<S>.train.csv)")
    p.set_defaults(run=_train)
    c = sub.add_parser("calibrate", help="Phase 1 calibration table of one member (the workflow's calibrate job)")
    add_member(c)
    c.add_argument("--seed", type=seed, required=True, help="the member's seed: names its calibration streams")
    add_config(c, "'calibration' and 'env' are read")
    c.add_argument("--out", required=True, help="calibration CSV")
    c.set_defaults(run=_calibrate)
    q = sub.add_parser("quantile", help="q_hat(alpha) of one member from its calibration CSV (the quantile job)")
    q.add_argument("--calibration", type=existing_file, required=True, help="the member's calibration CSV")
    q.add_argument("--seed", type=seed, required=True, help="the member's seed (recorded)")
    q.add_argument("--alpha", type=probability, required=True, help="miscoverage level in (0, 1)")
    add_config(q, "calibration.n_cal is read")
    q.add_argument("--out", required=True, help="quantile file (.json), as evaluate --quantiles reads it")
    q.set_defaults(run=_quantile)
    for name, helptext, run in (("evaluate", "one evaluation cell: per-trial outcomes of a controller", _evaluate),
                                ("certify", "Phase 2 certificates of a controller for the config's N_cert", _certify)):
        e = sub.add_parser(name, help=helptext)
        e.add_argument("--controller", required=True,
                       help="nominal, member<S>, ensemble<subset>_<strategy> or ensemble<subset>_<strategy>_<mode>")
        add_members(e, required=False, helptext="member checkpoints (.pt), in the order of the controller's seeds")
        e.add_argument("--quantiles", type=existing_file, nargs="+", help="per-alpha quantile files (JSON), in the "
                       "same order; for an ensemble in a mode other than per_member, its one file at that alpha")
        e.add_argument("--alpha", type=probability, default=None,
                       help="the quantiles' alpha in (0, 1) (recorded, and checked)")
        add_config(e, "'evaluation' or 'certify' is read")
        e.add_argument("--out", required=True, help="output CSV")
        e.set_defaults(run=run)
    k = sub.add_parser("compare", help="did a run reproduce the reference? each headline rate of RUN against "
                       "REFERENCE (Fisher's exact test per rate, Holm over them)")
    k.add_argument("results", metavar="RUN", type=existing_folder, help="a finished run's results folder (results/)")
    k.add_argument("reference", type=existing_folder, help="a reference folder, laid out alike (reference/highway)")
    k.add_argument("--out", help="also write OUT.csv and OUT.md")
    k.set_defaults(run=_compare)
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
    return run_command(parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
