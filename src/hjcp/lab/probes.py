"""Research probes: ``python -m hjcp.lab.probes nominal | quality | actor-gap | time-to-quality | failures``
(or ``hjcp probe ...``).

Each measures something about the highway's members and filters that no
workflow stage reports, on streams of its own, and prints it; none asserts.
What a workflow stage computes (the coverage audit, risk control, the
subsets) is the workflow's to compute: run its target instead.
"""

from __future__ import annotations

import sys

import torch

from hjcp.core.device import pin_torch
from hjcp.lab import subcommands
from hjcp.pipeline.arguments import (Parser, UsageError, add_members, add_threads, count, distinct, existing_file,
                                     positive, probability, run_command, writable_file, writable_folder)
from hjcp.pipeline.arguments import seed as seed_number
from hjcp.core.paper import PAPER_ALPHA
from hjcp.core.rollout import simulate
from hjcp.core.seeding import stream
from hjcp.evaluate.names import member_name
from hjcp.evaluate.quality import CURVE_ALPHAS, MAX_VIOLATION
from hjcp.lab.bench import highway_recipe
from hjcp.safety.filters import EnsembleFilter
from hjcp.safety.strategies import STRATEGIES
from hjcp.systems.highway import Highway


def _member_flags(parser, n_cal: bool = False, required: bool = True) -> None:
    """The flags of every command that measures trained members."""
    add_members(parser, required=required)
    if n_cal:
        parser.add_argument("--n-cal", type=count, default=10_000, help="calibration trajectories per member")
    add_threads(parser, torch.get_num_threads())


def _load_members(paths) -> dict:
    """seed -> member, for each checkpoint of ``--members``; each seed (read from its file) once."""
    from hjcp.learn.member import load_member

    members = {}
    for path in paths:
        member = load_member(path)
        seed = int(member.info["seed"])
        if seed in members:
            raise UsageError(f"--members: {path} is seed {seed} again; give each member once")
        members[seed] = member
    return members


def _configuration_flags(parser, modes: bool = True) -> None:
    """The ensemble configurations a command measures: strategies and calibration modes, all by default."""
    from hjcp.safety.modes import fixed_modes

    parser.add_argument("--strategies", nargs="+", default=list(STRATEGIES), choices=list(STRATEGIES))
    if modes:
        parser.add_argument("--modes", nargs="+", default=fixed_modes(), choices=fixed_modes())


def _calibrated_members(args, env) -> tuple[dict, dict]:
    """``--members`` loaded, and their scores on the workflow's calibration streams."""
    from hjcp.safety.calibration import calibrate_seeded

    members = _load_members(args.members)
    pin_torch(args.threads)
    return members, {s: calibrate_seeded(env, m, args.n_cal, s).score.to_numpy() for s, m in members.items()}


def probe_nominal(args) -> None:
    """pi_nom alone under each oncoming convention, with 95% Wilson intervals."""
    from hjcp.core.conformal import wilson_interval
    from hjcp.core.nominal import NominalController

    pin_torch(args.threads)
    for oncoming in ("front", "lateral"):
        env = Highway(oncoming=oncoming)
        out = simulate(env, NominalController(env), env.sample_initial(args.trials, generator=stream("nominal", 0)))
        k = int(out.violated.sum())
        lo, hi = wilson_interval(k, args.trials)
        print(f"oncoming={oncoming}: nominal-only violation {k / args.trials:.4f} [{lo:.4f}, {hi:.4f}] "
              f"over {args.trials} trials, success {out.success.double().mean().item():.4f}")


def probe_quality(args) -> None:
    """The members issue's quality bar, on the alpha curve: per member, the alpha of highest success among those
    with violation <= --max-violation, chosen on a selection stream and reported on a disjoint one."""
    import json

    import pandas as pd

    from hjcp.safety.calibration import calibrate_seeded
    from hjcp.learn.config import DDPGConfig
    from hjcp.artifacts import read_scores, write_csv
    from hjcp.learn.member import save_member
    from hjcp.evaluate.quality import judge
    from hjcp.pipeline.train_member import fit

    out = writable_file("--out", args.out, ".csv") if args.out else None
    if args.train is not None:
        if args.members or args.calibration:
            raise UsageError("--train: trains --seeds here, so give neither --members nor --calibration")
        try:
            recipe = DDPGConfig.from_dict(json.loads(args.train))
        except (ValueError, TypeError) as exc:  # JSONDecodeError is a ValueError
            raise UsageError(f"--train: not a JSON object of DDPGConfig fields ({exc})") from None
        seeds = distinct("--seeds", args.seeds)
        saved = writable_folder("--out-members", args.out_members) if args.out_members else None
        members = dict.fromkeys(seeds)
    else:
        if not args.members:
            raise UsageError("--members: give the member checkpoints to judge, or --train to train them here")
        if args.out_members:
            raise UsageError("--out-members: only with --train")
        members = _load_members(args.members)
        if args.calibration and len(args.calibration) != len(members):
            raise UsageError(f"--calibration: {len(args.calibration)} file(s) for {len(members)} member(s); give "
                             "one calibration CSV per member, in the order of --members")
    checkpoints = dict(zip(members, args.members or []))
    calibrations = dict(zip(members, args.calibration or []))
    stored_scores = {s: read_scores(path) for s, path in calibrations.items()}  # a bad file is named before work
    pin_torch(args.threads)
    env = Highway()
    selection_x0 = env.sample_initial(args.trials, generator=stream("quality-selection", 0))
    report_x0 = env.sample_initial(args.trials, generator=stream("quality-report", 0))
    rows, curves = [], []
    for seed, member in members.items():
        row = {"seed": seed}
        if args.train is not None:
            result = fit(recipe, seed, env=env, log=lambda line: None)
            member = result.member
            if saved is not None:
                saved.mkdir(exist_ok=True)
                save_member(saved / f"seed{seed}.pt", member)
            row.update(train_s=result.wall_s, updates_per_s=result.updates_per_s,
                       stopped_update=result.stop["stopped_update"], stop_reason=result.stop["reason"],
                       selected_update=result.selected_update)
        else:
            timing = checkpoints[seed].with_suffix(".json")
            if timing.is_file():  # written beside scratch members, if any
                row["train_s"] = json.loads(timing.read_text()).get("wall_s")
        if seed in stored_scores:
            scores = stored_scores[seed]
        else:
            scores = calibrate_seeded(env, member, args.n_cal, seed).score.to_numpy()
        verdict = judge(env, member, scores, selection_x0, report_x0, args.alphas, args.max_violation)
        curves.append(verdict.selection.assign(seed=seed))
        row.update(verdict.row())
        rows.append(row)
        r = verdict.row()
        print(f"member {seed}: alpha {r['alpha']}  q_hat {r['q_hat']:.3f}  violation {r['violation']:.3f}  "
              f"success {r['success']:.3f}  timeouts {r['timeouts']:.3f}", flush=True)
    table = pd.DataFrame(rows)
    pd.set_option("display.width", 200)
    if args.curves:
        print("\nselection curves (" + f"{args.trials} trials per alpha):")
        print(pd.concat(curves).pivot(index="alpha", columns="seed", values=["violation", "success"])
              .round(3).to_string())
    print(f"\nchosen on {args.trials} selection trials, reported on {args.trials} disjoint trials "
          f"(violation <= {args.max_violation:g}); violation_high and success_low are 95% Wilson bounds:")
    print(table.round(3).to_string(index=False))
    ok = table.success >= args.goal
    print(f"seeds reaching success >= {args.goal:g} at violation <= {args.max_violation:g}: {int(ok.sum())} of "
          f"{len(table)}; median success {table.success.median():.3f}, spread "
          f"{table.success.max() - table.success.min():.3f}")
    if out is not None:
        write_csv(out, table)
        write_csv(out.with_suffix(".curves.csv"), pd.concat(curves))


def probe_failures(args) -> None:
    """Anatomy of the full ensemble's failures on trials where every member alone passes (hjcp.lab.ensemble_failures)."""
    from hjcp.core.conformal import conformal_quantile
    from hjcp.lab.ensemble_failures import diagnose

    env = Highway()
    loaded, scores = _calibrated_members(args, env)
    seeds = list(loaded)
    members = [loaded[s] for s in seeds]
    qs = [conformal_quantile(scores[s], args.alpha) for s in seeds]
    x0 = env.sample_initial(args.trials, generator=stream("evaluation", 0))
    if args.decompose:
        from hjcp.core.conformal import wilson_interval
        from hjcp.lab.ensemble_failures import decompose

        print(f"Algorithm 2's two choices apart, alpha {args.alpha:g}, {args.trials} trials (95% Wilson intervals); "
              "'any' and 'argmax' are the paper's multiple")
        def name(j, paper):
            return paper if j is None else member_name(seeds[j])

        for row in decompose(env, members, qs, x0):
            lo, hi = wilson_interval(row["violated"], row["trials"])
            print(f"release {name(row['release'], 'any'):>8}, fallback {name(row['fallback'], 'argmax'):>8}: "
                  f"violation {row['violated'] / row['trials']:.4f} [{lo:.4f}, {hi:.4f}], success "
                  f"{row['succeeded'] / row['trials']:.4f}, share of steps on pi_safe {row['safe_share']:.3f}",
                  flush=True)
        return
    alone = [EnsembleFilter([m], [q], env=env) for m, q in zip(members, qs)]
    for strategy in args.strategies:
        d = diagnose(env, EnsembleFilter(members, qs, strategy, env=env), alone, x0, args.window)
        by_seed = ", ".join(f"{member_name(seeds[j])} {d.releases.get(j, 0)}" for j in range(len(seeds)))
        print(f"{strategy}: {d.trials} of {args.trials} trials fail under the ensemble while every member alone "
              f"passes; in their last {d.window} steps pi_nom was released {d.released_steps} times, by {by_seed}; "
              f"{d.switches} policy switches and {d.member_changes} changes of the active member over those trials; "
              f"{d.mismatched} of the {d.handoffs} safe steps right after a release were taken by a member other "
              "than the releasing one")


def probe_actor_gap(args) -> None:
    """pi_safe against its own critic (hjcp.evaluate.quality.actor_gap) on calibration-like states, near V = 0."""
    from hjcp.safety.calibration import visited_states
    from hjcp.evaluate.quality import actor_gap

    members = _load_members(args.members)
    pin_torch(args.threads)
    env = Highway()
    for seed, member in members.items():
        x, _ = visited_states(env, EnsembleFilter([member], [0.0], env=env), args.states,
                              initial_generator=stream("actor-gap", seed), pick_generator=stream("actor-gap-pick", seed))
        gap, q = actor_gap(member, x, controls=args.controls, generator=stream("actor-gap-controls", seed))
        near = q.abs() < args.near
        print(f"member {seed}: {int(near.sum())} states with |Q(x, pi_safe(x))| < {args.near:g}: median gap "
              f"{float(gap[near].median()):.3f}, share above 0.1 {float((gap[near] > 0.1).float().mean()):.3f}")


def probe_time_to_quality(args) -> None:
    """Wall time to a member of quality >= --target on its alpha curve: hjcp's DDPG, then SB3's on the same backup."""
    import dataclasses
    import json

    import pandas as pd

    import numpy as np

    from hjcp.lab.time_to_quality import race

    if not args.hjcp_only:
        try:
            import stable_baselines3  # noqa: F401
        except ImportError:
            raise SystemExit("hjcp probe time-to-quality needs the bench extra for SB3's side: "
                             "pip install -e '.[bench]' (or pass --hjcp-only)")
    from hjcp.learn.config import DDPGConfig

    pin_torch(1)
    train_section = highway_recipe(args.config) if args.config else {}
    try:
        cfg = DDPGConfig.from_dict({**train_section, **json.loads(args.train)})
    except (ValueError, TypeError) as exc:
        raise UsageError(f"--train: not a JSON object of DDPGConfig fields ({exc})") from None
    cfg = dataclasses.replace(cfg, eval_every=args.eval_every, threads=1)
    env = Highway()
    options = {"n_cal": args.n_cal, "trials": args.trials, "max_violation": args.max_violation}
    print(f"setup: {'x'.join(map(str, cfg.hidden_sizes))} nets, batch {cfg.batch_size}, one thread each; "
          f"validation every {cfg.eval_every} updates: {args.n_cal} calibration trajectories and "
          f"{args.trials} trials per alpha, quality = best success at violation <= {args.max_violation:g}; "
          f"SB3 capped at {args.cap:g}x hjcp's time", flush=True)
    pd.set_option("display.width", 200)
    reached = {}
    for seed in args.seeds:
        ours, theirs = race(env, cfg, seed, target=args.target, cap_factor=args.cap, validator_options=options,
                            against_sb3=not args.hjcp_only)
        for run in (ours, theirs):
            if run is None:
                continue
            print(f"\nseed {seed}, {run.learner} (training clock; validation took {run.validating_s:.0f} s more):")
            print(run.history.round(3).to_string(index=False))
        print(ours.line(args.target))
        reached[seed] = ours.first["train_s"] if ours.first else None
        if theirs is None:
            continue
        print(theirs.line(args.target))
        if ours.first and theirs.first:
            print(f"time to quality: hjcp is {theirs.first['train_s'] / ours.first['train_s']:.2f}x faster")
        elif ours.first:
            print(f"time to quality: SB3 not reached within {args.cap:g}x hjcp's {ours.first['train_s']:.0f} s, "
                  f"so hjcp is more than {args.cap:g}x faster")
        else:
            print("time to quality: hjcp did not reach the target within its budget")
    times = [t for t in reached.values() if t is not None]
    print(f"\nhjcp reached quality {args.target:g} on {len(times)} of {len(reached)} seeds"
          + (f": median {np.median(times):.1f} s, worst {max(times):.1f} s of training" if times else ""))


def build_parser() -> Parser:
    parser = Parser(prog="hjcp probe", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    nm = sub.add_parser("nominal", help="pi_nom's violation rate under both oncoming conventions")
    nm.add_argument("--trials", type=count, default=20_000)
    add_threads(nm, torch.get_num_threads())
    nm.set_defaults(run=probe_nominal)
    q = sub.add_parser("quality", help="each member judged on its alpha curve on held-out trials")
    _member_flags(q, required=False)
    q.add_argument("--calibration", type=existing_file, nargs="+", metavar="FILE",
                   help="the members' calibration CSVs, in the order of --members (default: calibrate here)")
    q.add_argument("--train", default=None, help="JSON DDPGConfig overrides: train each of --seeds here instead")
    q.add_argument("--seeds", type=seed_number, nargs="+", default=[1, 2, 3, 4, 5],
                   help="with --train: the seeds to train")
    q.add_argument("--out-members", default=None, help="with --train: write the members to this folder")
    q.add_argument("--n-cal", type=count, default=10_000)
    q.add_argument("--alphas", type=probability, nargs="+", default=list(CURVE_ALPHAS))
    q.add_argument("--max-violation", type=probability, default=MAX_VIOLATION)
    q.add_argument("--goal", type=probability, default=0.95, help="success goal counted in the last line")
    q.add_argument("--trials", type=count, default=2000, help="trials of the selection and of the report stream")
    q.add_argument("--curves", action="store_true", help="also print every member's selection curve")
    q.add_argument("--out", default=None, help="write the table here (.csv), and the curves beside it (.curves.csv)")
    q.set_defaults(run=probe_quality)
    f = sub.add_parser("failures", help="the full ensemble's failures where every member alone passes, in counts")
    _member_flags(f, n_cal=True)
    f.add_argument("--alpha", type=probability, default=PAPER_ALPHA)
    f.add_argument("--window", type=count, default=10, help="steps before the failure whose releases are counted")
    f.add_argument("--trials", type=count, default=2000)
    _configuration_flags(f, modes=False)
    f.add_argument("--decompose", action="store_true", help="instead: which member's release and which member's "
                   "pi_safe, apart (hjcp.lab.ensemble_failures.decompose)")
    f.set_defaults(run=probe_failures)
    g = sub.add_parser("actor-gap", help="how far each pi_safe is from maximising its own critic, near V = 0")
    add_members(g)
    g.add_argument("--states", type=count, default=500)
    g.add_argument("--controls", type=count, default=1024)
    g.add_argument("--near", type=positive, default=2.0)
    add_threads(g, 1)
    g.set_defaults(run=probe_actor_gap)
    t = sub.add_parser("time-to-quality", help="wall time to a good member: hjcp's DDPG against SB3's, same backup")
    t.add_argument("--seeds", type=seed_number, nargs="+", default=[1])
    t.add_argument("--config", type=existing_file, default="config.yaml",
                   help="workflow config whose highway recipe (with train:'s overrides) is the one raced")
    t.add_argument("--train", default="{}", help="JSON DDPGConfig overrides on top of it")
    t.add_argument("--target", type=probability, default=0.95,
                   help="quality to reach (success at violation <= bound)")
    t.add_argument("--max-violation", type=probability, default=MAX_VIOLATION)
    t.add_argument("--eval-every", type=count, default=2500, help="updates between validations")
    t.add_argument("--n-cal", type=count, default=1000, help="held-out calibration trajectories per validation")
    t.add_argument("--trials", type=count, default=500, help="held-out trials per alpha per validation")
    t.add_argument("--cap", type=positive, default=10.0, help="SB3's time limit, as a multiple of hjcp's")
    t.add_argument("--hjcp-only", action="store_true", help="time hjcp's learner alone, without SB3's race")
    t.set_defaults(run=probe_time_to_quality)
    return parser


def commands() -> list[str]:
    return subcommands(build_parser())


def main(argv=None) -> int:
    return run_command(build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
