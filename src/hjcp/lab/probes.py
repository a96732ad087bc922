"""Research probes: ``python -m hjcp.lab.probes nominal | quality | actor-gap | time-to-quality | failures``
(or ``hjcp probe ...``).

Each measures something about the highway's members and filters that no
workflow stage reports, on streams of its own, and prints it; none asserts.
What a workflow stage computes (the coverage audit, risk control, the
subsets) is the workflow's to compute: run its target instead.
"""

from __future__ import annotations

import argparse
import sys

import torch

from hjcp.core.device import pin_torch
from hjcp.lab import run_command, subcommands
from hjcp.core.paper import PAPER_ALPHA
from hjcp.core.rollout import simulate
from hjcp.core.seeding import stream
from hjcp.evaluate.quality import CURVE_ALPHAS, MAX_VIOLATION
from hjcp.lab.bench import highway_recipe
from hjcp.safety.filters import EnsembleFilter
from hjcp.safety.strategies import STRATEGIES
from hjcp.systems.highway import Highway


def _member_flags(parser, n_cal: bool = False) -> None:
    """The flags of every command that measures trained members."""
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    parser.add_argument("--members", default="results/members", help="folder of seed{S}.pt")
    if n_cal:
        parser.add_argument("--n-cal", type=int, default=10_000, help="calibration trajectories per member")
    parser.add_argument("--threads", type=int, default=torch.get_num_threads())


def _configuration_flags(parser, modes: bool = True) -> None:
    """The ensemble configurations a command measures: strategies and calibration modes, all by default."""
    from hjcp.safety.modes import MODES

    parser.add_argument("--strategies", nargs="+", default=list(STRATEGIES), choices=list(STRATEGIES))
    if modes:
        parser.add_argument("--modes", nargs="+", default=list(MODES), choices=list(MODES))


def _calibrated_members(args, env) -> tuple[dict, dict]:
    """``--seeds`` loaded from ``--members`` and their scores on the workflow's calibration streams."""
    from pathlib import Path

    from hjcp.safety.calibration import calibrate_seeded
    from hjcp.learn.member import load_member

    pin_torch(args.threads)
    members = {s: load_member(Path(args.members) / f"seed{s}.pt") for s in args.seeds}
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
    from pathlib import Path

    import pandas as pd

    from hjcp.safety.calibration import calibrate_seeded
    from hjcp.learn.config import DDPGConfig
    from hjcp.artifacts import read_scores
    from hjcp.learn.member import load_member, save_member
    from hjcp.evaluate.quality import judge
    from hjcp.pipeline.train_member import fit

    pin_torch(args.threads)
    env = Highway()
    selection_x0 = env.sample_initial(args.trials, generator=stream("quality-selection", 0))
    report_x0 = env.sample_initial(args.trials, generator=stream("quality-report", 0))
    rows, curves = [], []
    for seed in args.seeds:
        row = {"seed": seed}
        if args.train is not None:
            result = fit(DDPGConfig.from_dict(json.loads(args.train)), seed, env=env, log=lambda line: None)
            member = result.member
            if args.save:
                save_member(Path(args.save) / f"seed{seed}.pt", member)
            row.update(train_s=result.wall_s, updates_per_s=result.updates_per_s,
                       stopped_update=result.stop["stopped_update"], stop_reason=result.stop["reason"],
                       selected_update=result.selected_update)
        else:
            member = load_member(Path(args.members) / f"seed{seed}.pt")
            timing = Path(args.members) / f"seed{seed}.json"  # written beside scratch members, if any
            if timing.is_file():
                row["train_s"] = json.loads(timing.read_text()).get("wall_s")
        if args.calibration is not None:
            scores = read_scores(Path(args.calibration) / f"seed{seed}.csv")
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
    if args.save_table:
        table.to_csv(args.save_table, index=False)
        pd.concat(curves).to_csv(Path(args.save_table).with_suffix(".curves.csv"), index=False)


def probe_failures(args) -> None:
    """Anatomy of the full ensemble's failures on trials where every member alone passes (hjcp.lab.ensemble_failures)."""
    from hjcp.core.conformal import conformal_quantile
    from hjcp.lab.ensemble_failures import diagnose

    env = Highway()
    seeds = list(args.seeds)
    loaded, scores = _calibrated_members(args, env)
    members = [loaded[s] for s in seeds]
    qs = [conformal_quantile(scores[s], args.alpha) for s in seeds]
    x0 = env.sample_initial(args.trials, generator=stream("evaluation", 0))
    if args.decompose:
        from hjcp.core.conformal import wilson_interval
        from hjcp.lab.ensemble_failures import decompose

        print(f"Algorithm 2's two choices apart, alpha {args.alpha:g}, {args.trials} trials (95% Wilson intervals); "
              "'any' and 'argmax' are the paper's multiple")
        def name(j, paper):
            return paper if j is None else f"member{seeds[j]}"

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
        by_seed = ", ".join(f"member{seeds[j]} {d.releases.get(j, 0)}" for j in range(len(seeds)))
        print(f"{strategy}: {d.trials} of {args.trials} trials fail under the ensemble while every member alone "
              f"passes; in their last {d.window} steps pi_nom was released {d.released_steps} times, by {by_seed}; "
              f"{d.switches} policy switches and {d.member_changes} changes of the active member over those trials; "
              f"{d.mismatched} of the {d.handoffs} safe steps right after a release were taken by a member other "
              "than the releasing one")


def probe_actor_gap(args) -> None:
    """pi_safe against its own critic (hjcp.evaluate.quality.actor_gap) on calibration-like states, near V = 0."""
    from hjcp.safety.calibration import visited_states
    from hjcp.learn.member import load_member
    from hjcp.evaluate.quality import actor_gap

    pin_torch(args.threads)
    env = Highway()
    for seed in args.seeds:
        member = load_member(f"{args.members}/seed{seed}.pt")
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
    cfg = DDPGConfig.from_dict({**train_section, **json.loads(args.train)})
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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="hjcp probe", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    nm = sub.add_parser("nominal", help="pi_nom's violation rate under both oncoming conventions")
    nm.add_argument("--trials", type=int, default=20_000)
    nm.add_argument("--threads", type=int, default=torch.get_num_threads())
    nm.set_defaults(run=probe_nominal)
    q = sub.add_parser("quality", help="each member judged on its alpha curve on held-out trials")
    _member_flags(q)
    q.add_argument("--calibration", default=None, help="folder of seed{S}.csv (default: calibrate here)")
    q.add_argument("--train", default=None, help="JSON DDPGConfig overrides: train each seed here instead")
    q.add_argument("--save", default=None, help="with --train: write the members to this folder")
    q.add_argument("--n-cal", type=int, default=10_000)
    q.add_argument("--alphas", type=float, nargs="+", default=list(CURVE_ALPHAS))
    q.add_argument("--max-violation", type=float, default=MAX_VIOLATION)
    q.add_argument("--goal", type=float, default=0.95, help="success goal counted in the last line")
    q.add_argument("--trials", type=int, default=2000, help="trials of the selection and of the report stream")
    q.add_argument("--curves", action="store_true", help="also print every member's selection curve")
    q.add_argument("--save-table", default=None, help="write the table (and .curves.csv) here")
    q.set_defaults(run=probe_quality)
    f = sub.add_parser("failures", help="the full ensemble's failures where every member alone passes, in counts")
    _member_flags(f, n_cal=True)
    f.add_argument("--alpha", type=float, default=PAPER_ALPHA)
    f.add_argument("--window", type=int, default=10, help="steps before the failure whose releases are counted")
    f.add_argument("--trials", type=int, default=2000)
    _configuration_flags(f, modes=False)
    f.add_argument("--decompose", action="store_true", help="instead: which member's release and which member's "
                   "pi_safe, apart (hjcp.lab.ensemble_failures.decompose)")
    f.set_defaults(run=probe_failures)
    g = sub.add_parser("actor-gap", help="how far each pi_safe is from maximising its own critic, near V = 0")
    g.add_argument("--members", required=True, help="folder of seed{S}.pt")
    g.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    g.add_argument("--states", type=int, default=500)
    g.add_argument("--controls", type=int, default=1024)
    g.add_argument("--near", type=float, default=2.0)
    g.add_argument("--threads", type=int, default=1)
    g.set_defaults(run=probe_actor_gap)
    t = sub.add_parser("time-to-quality", help="wall time to a good member: hjcp's DDPG against SB3's, same backup")
    t.add_argument("--seeds", type=int, nargs="+", default=[1])
    t.add_argument("--config", default="config.yaml",
                   help="workflow config whose highway recipe (with train:'s overrides) is the one raced")
    t.add_argument("--train", default="{}", help="JSON DDPGConfig overrides on top of it")
    t.add_argument("--target", type=float, default=0.95, help="quality to reach (success at violation <= bound)")
    t.add_argument("--max-violation", type=float, default=MAX_VIOLATION)
    t.add_argument("--eval-every", type=int, default=2500, help="updates between validations")
    t.add_argument("--n-cal", type=int, default=1000, help="held-out calibration trajectories per validation")
    t.add_argument("--trials", type=int, default=500, help="held-out trials per alpha per validation")
    t.add_argument("--cap", type=float, default=10.0, help="SB3's time limit, as a multiple of hjcp's")
    t.add_argument("--hjcp-only", action="store_true", help="time hjcp's learner alone, without SB3's race")
    t.set_defaults(run=probe_time_to_quality)
    return parser


def commands() -> list[str]:
    return subcommands(build_parser())


def main(argv=None) -> None:
    run_command(build_parser(), argv)


if __name__ == "__main__":
    main(sys.argv[1:])
