"""Benchmarks: ``python -m hjcp.bench rollout`` and ``python -m hjcp.bench ddpg``.

These measure; they never assert. Every ratio is of two numbers measured in
the same run, and repeated timings are reported as medians.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import torch
from torch.utils.flop_counter import FlopCounterMode

from hjcp.env import Highway
from hjcp.filters import EnsembleFilter
from hjcp.member import DDPGMember, build_networks
from hjcp.paper_values import PAPER_ALPHA
from hjcp.quality import CURVE_ALPHAS, MAX_VIOLATION
from hjcp.rollout import simulate
from hjcp.seeding import stream
from hjcp.strategies import STRATEGIES


def random_members(m: int, hidden: list[int], env: Highway, seed: int = 0) -> list[DDPGMember]:
    """Untrained members with the learner's architecture, normalised on initial states."""
    out = []
    for j in range(m):
        actor, critic = build_networks(hidden, env, stream("bench-init", seed, j))
        actor.normalizer.fit(env.sample_initial(4096, generator=stream("bench-norm", seed, j)))
        out.append(DDPGMember(actor, critic, env, gamma=0.95))
    return out


def matmul_peak(size: int = 2048, repeats: int = 7) -> float:
    """Median GFLOP/s of an fp32 ``size x size`` matrix multiply on this machine's threads."""
    g = torch.Generator().manual_seed(0)
    a, b = torch.randn(size, size, generator=g), torch.randn(size, size, generator=g)
    torch.mm(a, b)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        torch.mm(a, b)
        times.append(time.perf_counter() - start)
    return 2 * size**3 / statistics.median(times) / 1e9


def _per_trial_loop(env: Highway, ctrl, x0: torch.Tensor) -> int:
    """The gym-style baseline: one trial at a time, one Python iteration per step."""
    steps = 0
    with torch.inference_mode():
        for i in range(x0.shape[0]):
            x = x0[i : i + 1]
            ctrl.reset(1)
            if env.margin(x).item() <= 0:
                continue
            for _ in range(env.horizon):
                x = env.step(x, ctrl.act(x))
                steps += 1
                if env.margin(x).item() <= 0 or env.reached_goal(x).item():
                    break
    return steps


def bench_rollout(args) -> None:
    torch.set_num_threads(args.threads)
    torch.set_flush_denormal(True)
    env = Highway()
    members = random_members(args.members, args.hidden, env)
    # Quantiles that put the random members' switching at a realistic share of steps: pi_safe
    # acts only when every member's bound is <= 0, so each member's must be at share**(1/M).
    x_probe = env.sample_initial(2000, generator=stream("bench-probe", 0))
    level = args.switch_share ** (1 / len(members))
    qs = [float(m.value(x_probe).quantile(level)) for m in members]
    ctrl = EnsembleFilter(members, qs, args.strategy, env=env)
    x0 = env.sample_initial(args.trials, generator=stream("bench-x0", 0))

    with FlopCounterMode(display=False) as counter:
        counted = simulate(env, ctrl, x0)
    flops = counter.get_total_flops()
    env_steps = int(counted.steps.sum())
    loop_x0 = x0[: args.loop_trials]

    # Interleaved, so that the shared machine's noise hits all three measurements alike.
    peaks, batched_s, loop_s, loop_steps = [], [], [], 0
    for _ in range(args.repeats):
        peaks.append(matmul_peak())
        start = time.perf_counter()
        out = simulate(env, ctrl, x0)
        batched_s.append(time.perf_counter() - start)
        assert torch.equal(out.steps, counted.steps)
        start = time.perf_counter()
        loop_steps = _per_trial_loop(env, ctrl, loop_x0)
        loop_s.append(time.perf_counter() - start)
    batched, loop, peak = statistics.median(batched_s), statistics.median(loop_s), statistics.median(peaks)
    batched_rate, loop_rate = env_steps / batched, loop_steps / loop
    achieved = flops / batched / 1e9
    print(f"setup: {args.members}-member '{args.strategy}' ensemble, {'x'.join(map(str, args.hidden))} MLPs, "
          f"{args.trials} trials, {env_steps} env-steps, {args.threads} threads, "
          f"safe policy on {counted.safe_steps.sum().item() / env_steps:.1%} of steps; "
          f"medians of {args.repeats} interleaved repeats")
    print(f"batched: {batched_rate:,.0f} env-steps/s ({batched:.2f} s; runs {', '.join(f'{t:.2f}' for t in batched_s)})")
    print(f"per-trial loop: {loop_rate:,.0f} env-steps/s ({loop_steps} env-steps of {args.loop_trials} trials "
          f"in {loop:.2f} s)")
    print(f"ratio: {batched_rate / loop_rate:.0f}x")
    print(f"achieved: {achieved:.1f} GFLOP/s ({flops / 1e9:.1f} GFLOP counted by torch's FlopCounterMode)")
    print(f"matmul peak: {peak:.1f} GFLOP/s (2048^3 fp32); achieved/peak: {achieved / peak:.0%}")


def bench_ddpg(args) -> None:
    try:
        from stable_baselines3 import DDPG
        from stable_baselines3.common.noise import NormalActionNoise
    except ImportError:
        raise SystemExit("python -m hjcp.bench ddpg needs the bench extra: pip install -e '.[bench]'")
    import numpy as np

    from hjcp.ddpg import DDPGConfig, train

    torch.set_num_threads(args.threads)
    torch.set_flush_denormal(True)
    hidden = list(args.hidden)

    def ours() -> float:
        cfg = DDPGConfig(hidden_sizes=hidden, batch_size=args.batch_size, total_updates=args.updates,
                         warmup_steps=max(1, args.batch_size // 64), eval_every=args.updates, eval_trials=50,
                         log_every=args.updates, threads=args.threads)
        start = time.perf_counter()
        train(cfg, seed=0, log=lambda line: None)
        return time.perf_counter() - start

    def sb3() -> float:
        # SB3 maximises a discounted sum of rewards (here h), not the HJ backup: this measures the training
        # machinery on the same environment, not the objective.
        from hjcp.gym_env import HighwayEnv

        env = HighwayEnv()
        model = DDPG("MlpPolicy", env, learning_rate=1e-4, buffer_size=100_000, learning_starts=args.batch_size,
                     batch_size=args.batch_size, tau=0.005, gamma=0.95, train_freq=1, gradient_steps=1,
                     action_noise=NormalActionNoise(np.zeros(2), 0.1 * np.ones(2)),
                     policy_kwargs={"net_arch": {"pi": hidden, "qf": hidden}}, seed=0, device="cpu", verbose=0)
        start = time.perf_counter()
        model.learn(total_timesteps=args.batch_size + args.updates)
        elapsed = time.perf_counter() - start
        if model._n_updates != args.updates:
            raise RuntimeError(f"SB3 made {model._n_updates} updates, expected {args.updates}")
        return elapsed

    times = {"hjcp": [], "sb3": []}
    for _ in range(args.repeats):  # interleaved, so that machine noise hits both alike
        times["hjcp"].append(ours())
        times["sb3"].append(sb3())
    med = {k: statistics.median(v) for k, v in times.items()}
    print(f"setup: {'x'.join(map(str, hidden))} actor and critic, batch {args.batch_size}, {args.updates} gradient "
          f"updates each, {args.threads} thread(s), median of {args.repeats} interleaved runs")
    print(f"hjcp DDPG: {med['hjcp']:.1f} s ({args.updates / med['hjcp']:.0f} updates/s, 64 batched envs, "
          f"4 updates per batched step)")
    print(f"SB3 DDPG:  {med['sb3']:.1f} s ({args.updates / med['sb3']:.0f} updates/s, gymnasium wrapper, "
          f"1 env, 1 update per step)")
    print(f"ratio: hjcp is {med['sb3'] / med['hjcp']:.2f}x faster")


def bench_quality(args) -> None:
    """The members issue's quality bar, on the alpha curve: per member, the alpha of highest success among those
    with violation <= --max-violation, chosen on a selection stream and reported on a disjoint one."""
    import json
    from pathlib import Path

    import pandas as pd

    from hjcp.calibration import calibrate_seeded
    from hjcp.ddpg import DDPGConfig
    from hjcp.io import read_scores
    from hjcp.member import load_member, save_member
    from hjcp.quality import judge
    from hjcp.training import fit

    torch.set_num_threads(args.threads)
    torch.set_flush_denormal(True)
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
            row.update(train_s=result.wall_s, updates_per_s=result.updates_per_s)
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


def bench_risk(args) -> None:
    """Risk-controlled alpha (hjcp.risk): per member and for the full ensemble, the alpha chosen by Learn then
    Test on a selection stream for a trial violation target epsilon, then Phase 2 on a fresh stream."""
    import pandas as pd

    from hjcp.conformal import certify
    from hjcp.ensemble_calibration import MODES, joint_calibration, residuals
    from hjcp.evaluation import subset_label
    from hjcp.quality import controller_curve
    from hjcp.risk import learn_then_test

    env = Highway()
    members, scores = _calibrated_members(args, env)
    selection_x0 = env.sample_initial(args.trials, generator=stream("risk-selection", 0))
    fresh_x0 = env.sample_initial(args.n_cert, generator=stream("risk-certification", 0))

    joint = joint_calibration(residuals(env, [members[s] for s in args.seeds], args.n_cal,
                                        initial_generator=stream("joint-calibration", 0),
                                        pick_generator=stream("joint-pick", 0)))

    def policy(seeds, strategy, mode="per_member"):
        def make(alpha):
            qs = MODES[mode]([scores[s] for s in seeds], joint, alpha)
            ctrl = EnsembleFilter([members[s] for s in seeds], qs, strategy, env=env)
            return ctrl, qs[0] if len(seeds) == 1 else float("nan")
        return make

    policies = {f"member{s}": policy([s], "multiple") for s in args.seeds}
    for strategy in args.strategies:
        for mode in args.modes:
            policies[f"ensemble{subset_label(args.seeds)}_{strategy} {mode}"] = policy(list(args.seeds), strategy, mode)
    rows = []
    for name, make in policies.items():
        curve = controller_curve(env, make, args.alphas, selection_x0)
        ltt = learn_then_test(curve.alpha, curve.violations, args.trials, args.epsilon, args.delta)
        row = {"policy": name, "alpha": ltt.alpha}
        if ltt.alpha is not None:
            chosen = curve[curve.alpha == ltt.alpha].iloc[0]
            fresh = controller_curve(env, make, [ltt.alpha], fresh_x0).iloc[0]
            cert = certify(args.n_cert, int(fresh.violations), args.delta)
            row.update(selection_violation=chosen.violation, fresh_violation=fresh.violation,
                       certified_safe=cert.lower, success=fresh.success, timeouts=fresh.timeouts)
        rows.append(row)
        print(f"{name}: alpha {ltt.alpha}", flush=True)
    table = pd.DataFrame(rows)
    print(f"\nepsilon {args.epsilon:g}, delta {args.delta:g}: alpha by fixed-sequence Clopper-Pearson tests on "
          f"{args.trials} selection trials; fresh rates and the Phase 2 (1 - delta) lower bound on P(safe) over "
          f"{args.n_cert} fresh trials")
    print(table.round(4).to_string(index=False))


def bench_coverage(args) -> None:
    """The coverage audit (hjcp.coverage) at each alpha: (a) on fresh calibration-like states, (b) at the x_next
    states where the deployed filter's bound released pi_nom; for members, and for the full ensemble in every
    calibration mode (hjcp.ensemble_calibration.MODES). An ensemble's (a) is simultaneous: all M bounds hold."""
    import pandas as pd

    from hjcp.calibration import COVERAGE_STREAMS, calibrate_seeded
    from hjcp.conformal import conformal_quantile
    from hjcp.coverage import deployment_coverage, ensemble_fresh_coverage, fresh_coverage
    from hjcp.ensemble_calibration import MODES, joint_calibration, residuals
    from hjcp.evaluation import subset_label

    env = Highway()
    seeds = list(args.seeds)
    members, scores = _calibrated_members(args, env)
    fresh = {s: calibrate_seeded(env, m, args.n_fresh, s, streams=COVERAGE_STREAMS).score.to_numpy()
             for s, m in members.items()}
    ensemble = [members[s] for s in seeds]
    joint = joint_calibration(residuals(env, ensemble, args.n_cal, initial_generator=stream("joint-calibration", 0),
                                        pick_generator=stream("joint-pick", 0)))
    fresh_r = residuals(env, ensemble, args.n_fresh, initial_generator=stream("coverage-joint", 0),
                        pick_generator=stream("coverage-joint-pick", 0)).double()
    x0 = env.sample_initial(args.trials, generator=stream("coverage-deployment", 0))
    full = subset_label(seeds)
    rows = []
    for alpha in args.alphas:
        policies = {f"member{s}": ([s], [conformal_quantile(scores[s], alpha)], None) for s in seeds}
        for mode, quantiles in MODES.items():
            qs = quantiles([scores[s] for s in seeds], joint, alpha)
            policies[f"ensemble{full}_multiple {mode}"] = (seeds, qs, ensemble_fresh_coverage(fresh_r, qs))
        for name, (policy_seeds, qs, a) in policies.items():
            filt = EnsembleFilter([members[s] for s in policy_seeds], qs, "multiple", env=env)
            a = a or fresh_coverage(fresh[policy_seeds[0]], qs[0])
            b = deployment_coverage(env, filt, x0, stream("coverage-pick", 0))
            (a_lo, a_hi), (b_lo, b_hi) = a.interval, b.interval
            rows.append({"alpha": alpha, "policy": name, "target": 1 - alpha,
                         "fresh": a.rate, "fresh_low": a_lo, "fresh_high": a_hi,
                         "deployed": b.rate, "deployed_low": b_lo, "deployed_high": b_hi, "deployed_n": b.n})
        print(f"alpha {alpha:g} done", flush=True)
    table = pd.DataFrame(rows)
    pd.set_option("display.width", 220)
    print(f"\ncoverage of the bound V_j - q_j <= V*_j, 95% Wilson intervals. fresh: {args.n_fresh} calibration-like "
          "states (an ensemble's: of its own q = 0 rollouts, all M bounds at once); deployed: one x_next per "
          f"trial of {args.trials} where pi_nom acted, the releasing member's bound")
    print(table.round(4).to_string(index=False))
    if args.save_table:
        table.to_csv(args.save_table, index=False)


def bench_ensembles(args) -> None:
    """The workflow's subsets stage (hjcp.subsets) at any trial count: every subset of two or more members at one
    alpha, every strategy, every calibration mode (or those of --subsets, --strategies and --modes), against its
    mean member and its best member (Table 2's rule on the selection stream, both rates on the evaluation stream).
    The streams are the workflow's, so its 1,000 trials are the first 1,000 here."""
    import pandas as pd

    from hjcp.conformal import conformal_quantile
    from hjcp.evaluation import initial_states, outcome_frame, parse_controller, parse_subset, subset_label
    from hjcp.subsets import all_subsets, compare, evaluate_subsets, summary_markdown

    env = Highway()
    seeds = list(args.seeds)
    members, scores = _calibrated_members(args, env)
    streams = {name: initial_states(env, args.trials, name, 0) for name in ("selection", "evaluation")}
    cells = {name: pd.concat([outcome_frame(parse_controller(f"member{s}"), simulate(
        env, EnsembleFilter([members[s]], [conformal_quantile(scores[s], args.alpha)], env=env), x0), args.alpha)
        for s in seeds]) for name, x0 in streams.items()}
    subsets = [parse_subset(label) for label in args.subsets] if args.subsets else all_subsets(seeds)
    outside = sorted({s for subset in subsets for s in subset} - set(seeds))
    if outside:
        raise SystemExit(f"--subsets name seeds {outside} that are not in --seeds {seeds}")
    ensembles = evaluate_subsets(env, members, scores, subsets, args.alpha, streams["evaluation"],
                                 strategies=args.strategies, modes=args.modes, n_joint=args.n_joint)
    table = compare(ensembles, cells["evaluation"], cells["selection"], args.max_violation)
    if args.save_table:
        table.to_csv(args.save_table, index=False)
    markdown = summary_markdown(table)
    print(markdown[: markdown.index("| subset |")])
    pd.set_option("display.width", 250)
    largest = subset_label(max(subsets, key=len))
    full = table[table.subset == largest]
    print(f"the largest ensemble {largest} (best member {full.best_member.iloc[0]}):")
    print(full.drop(columns=["size", "alpha"]).round(4).to_string(index=False))


def bench_failures(args) -> None:
    """Anatomy of the full ensemble's failures on trials where every member alone passes (hjcp.ensemble_failures)."""
    from hjcp.conformal import conformal_quantile
    from hjcp.ensemble_failures import diagnose

    env = Highway()
    seeds = list(args.seeds)
    loaded, scores = _calibrated_members(args, env)
    members = [loaded[s] for s in seeds]
    qs = [conformal_quantile(scores[s], args.alpha) for s in seeds]
    x0 = env.sample_initial(args.trials, generator=stream("evaluation", 0))
    if args.decompose:
        from hjcp.conformal import wilson_interval
        from hjcp.ensemble_failures import decompose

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


def bench_nominal(args) -> None:
    """pi_nom alone under each oncoming convention, with 95% Wilson intervals."""
    from hjcp.conformal import wilson_interval
    from hjcp.nominal import NominalController

    torch.set_num_threads(args.threads)
    for oncoming in ("front", "lateral"):
        env = Highway(oncoming=oncoming)
        out = simulate(env, NominalController(), env.sample_initial(args.trials, generator=stream("nominal", 0)))
        k = int(out.violated.sum())
        lo, hi = wilson_interval(k, args.trials)
        print(f"oncoming={oncoming}: nominal-only violation {k / args.trials:.4f} [{lo:.4f}, {hi:.4f}] "
              f"over {args.trials} trials, success {out.success.double().mean().item():.4f}")


def _member_flags(parser, n_cal: bool = False) -> None:
    """The flags of every command that measures trained members."""
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    parser.add_argument("--members", default="results/members", help="folder of seed{S}.pt")
    if n_cal:
        parser.add_argument("--n-cal", type=int, default=10_000, help="calibration trajectories per member")
    parser.add_argument("--threads", type=int, default=torch.get_num_threads())


def _configuration_flags(parser, modes: bool = True) -> None:
    """The ensemble configurations a command measures: strategies and calibration modes, all by default."""
    from hjcp.ensemble_calibration import MODES

    parser.add_argument("--strategies", nargs="+", default=list(STRATEGIES), choices=list(STRATEGIES))
    if modes:
        parser.add_argument("--modes", nargs="+", default=list(MODES), choices=list(MODES))


def _calibrated_members(args, env) -> tuple[dict, dict]:
    """``--seeds`` loaded from ``--members`` and their scores on the workflow's calibration streams."""
    from pathlib import Path

    from hjcp.calibration import calibrate_seeded
    from hjcp.member import load_member

    torch.set_num_threads(args.threads)
    torch.set_flush_denormal(True)
    members = {s: load_member(Path(args.members) / f"seed{s}.pt") for s in args.seeds}
    return members, {s: calibrate_seeded(env, m, args.n_cal, s).score.to_numpy() for s, m in members.items()}


def bench_actor_gap(args) -> None:
    """pi_safe against its own critic (hjcp.quality.actor_gap) on calibration-like states, near V = 0."""
    from hjcp.calibration import visited_states
    from hjcp.member import load_member
    from hjcp.quality import actor_gap

    torch.set_num_threads(args.threads)
    env = Highway()
    for seed in args.seeds:
        member = load_member(f"{args.members}/seed{seed}.pt")
        x, _ = visited_states(env, EnsembleFilter([member], [0.0], env=env), args.states,
                              initial_generator=stream("actor-gap", seed), pick_generator=stream("actor-gap-pick", seed))
        gap, q = actor_gap(member, x, controls=args.controls, generator=stream("actor-gap-controls", seed))
        near = q.abs() < args.near
        print(f"member {seed}: {int(near.sum())} states with |Q(x, pi_safe(x))| < {args.near:g}: median gap "
              f"{float(gap[near].median()):.3f}, share above 0.1 {float((gap[near] > 0.1).float().mean()):.3f}")


def bench_time_to_quality(args) -> None:
    """Wall time to a member of quality >= --target on its alpha curve: hjcp's DDPG, then SB3's on the same backup."""
    import dataclasses
    import json

    import pandas as pd

    try:
        from hjcp.time_to_quality import race
        import stable_baselines3  # noqa: F401
    except ImportError:
        raise SystemExit("python -m hjcp.bench time-to-quality needs the bench extra: pip install -e '.[bench]'")
    from hjcp.ddpg import DDPGConfig

    torch.set_num_threads(1)
    torch.set_flush_denormal(True)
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
    for seed in args.seeds:
        ours, theirs = race(env, cfg, seed, target=args.target, cap_factor=args.cap, validator_options=options)
        for run in (ours, theirs):
            print(f"\nseed {seed}, {run.learner} (training clock; validation took {run.validating_s:.0f} s more):")
            print(run.history.round(3).to_string(index=False))
        print(ours.line(args.target))
        print(theirs.line(args.target))
        if ours.first and theirs.first:
            print(f"time to quality: hjcp is {theirs.first['train_s'] / ours.first['train_s']:.2f}x faster")
        elif ours.first:
            print(f"time to quality: SB3 not reached within {args.cap:g}x hjcp's {ours.first['train_s']:.0f} s, "
                  f"so hjcp is more than {args.cap:g}x faster")
        else:
            print("time to quality: hjcp did not reach the target within its budget")


def highway_recipe(path) -> dict:
    """The highway's recipe in the workflow config at ``path`` (its ``recipes.highway`` with ``train:``'s
    overrides): what the benchmarks that train on the highway run. A config of another system is refused."""
    from hjcp.config import ConfigError, load_config, running_system, training_recipe

    config = load_config(path)
    system = running_system(config)
    if system != "highway":
        raise ConfigError(f"--config {path}: env.system is {system!r}, but this benchmark trains on the highway")
    return training_recipe(config)


def bench_train(args) -> None:
    """A short training run of a config's highway recipe: its time, and a digest of the weights it ends with.

    The recipe is ``highway_recipe``'s with ``--updates`` updates, a curve validation every third of them
    (``--trials`` trials, as many calibration trajectories) and 50 warm-up steps. The digest is the
    SHA-256 of the actor's and the critic's tensors: a change that must not change the numbers (a faster
    update, say) must leave it as it was, on the same machine and torch.
    """
    import dataclasses
    import hashlib

    from hjcp.ddpg import DDPGConfig
    from hjcp.training import fit

    recipe = highway_recipe(args.config)
    recipe.update(total_updates=args.updates, eval_every=max(1, args.updates // 3), eval_trials=args.trials,
                  eval_calibration=args.trials, warmup_steps=50)
    cfg = dataclasses.replace(DDPGConfig.from_dict(recipe), threads=args.threads)
    times, digests = [], set()
    for _ in range(args.repeats):
        cpu, start = time.process_time(), time.perf_counter()
        result = fit(cfg, args.seed, env=Highway(), log=lambda line: None)
        times.append((time.perf_counter() - start, time.process_time() - cpu))
        h = hashlib.sha256()
        for net in (result.member.actor.net, result.member.critic.net):
            for tensor in net.state_dict().values():
                h.update(tensor.cpu().numpy().tobytes())
        digests.add(h.hexdigest()[:16])
    wall, cpu = (statistics.median(t[i] for t in times) for i in (0, 1))
    print(f"{args.updates} updates of {args.config}'s recipe, seed {args.seed}, {args.threads} thread(s), "
          f"{args.repeats} run(s): median {wall:.2f} s wall, {cpu:.2f} s CPU, {args.updates / wall:.1f} updates/s; "
          f"weights digest {', '.join(sorted(digests))}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="hjcp bench", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("rollout", help="batched filter rollouts against a per-trial Python loop")
    p.add_argument("--members", type=int, default=5)
    p.add_argument("--hidden", type=int, nargs="+", default=[256, 256])
    p.add_argument("--strategy", default="multiple", choices=list(STRATEGIES))
    p.add_argument("--trials", type=int, default=10_000)
    p.add_argument("--loop-trials", type=int, default=20)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--switch-share", type=float, default=0.2,
                   help="share of steps on which pi_safe should act; sets the random members' quantiles")
    p.add_argument("--threads", type=int, default=torch.get_num_threads())
    p.set_defaults(run=bench_rollout)
    d = sub.add_parser("ddpg", help="hjcp's DDPG against Stable-Baselines3's on the same environment")
    d.add_argument("--updates", type=int, default=3000)
    d.add_argument("--hidden", type=int, nargs="+", default=[256, 256])
    d.add_argument("--batch-size", type=int, default=256)
    d.add_argument("--repeats", type=int, default=3)
    d.add_argument("--threads", type=int, default=1)
    d.set_defaults(run=bench_ddpg)
    nm = sub.add_parser("nominal", help="pi_nom's violation rate under both oncoming conventions")
    nm.add_argument("--trials", type=int, default=20_000)
    nm.add_argument("--threads", type=int, default=torch.get_num_threads())
    nm.set_defaults(run=bench_nominal)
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
    q.set_defaults(run=bench_quality)
    c = sub.add_parser("coverage", help="coverage audit of the conformal bound, fresh and at deployment")
    _member_flags(c, n_cal=True)
    c.add_argument("--n-fresh", type=int, default=2000, help="fresh calibration-like states per member")
    c.add_argument("--alphas", type=float, nargs="+", default=[0.01, PAPER_ALPHA, 0.15])
    c.add_argument("--trials", type=int, default=2000, help="deployment trials")
    c.add_argument("--save-table", default=None)
    c.set_defaults(run=bench_coverage)
    e = sub.add_parser("ensembles", help="every subset's ensemble, every strategy and mode, vs its best member")
    _member_flags(e, n_cal=True)
    e.add_argument("--alpha", type=float, default=PAPER_ALPHA)
    e.add_argument("--max-violation", type=float, default=MAX_VIOLATION, help="the best-member rule's bound")
    e.add_argument("--trials", type=int, default=2000)
    e.add_argument("--n-joint", type=int, default=2000, help="states of each subset's joint calibration (the "
                   "workflow's subsets.n_joint)")
    e.add_argument("--subsets", nargs="+", default=None, help="labels such as 1-5 or 1+3 (default: all 26)")
    _configuration_flags(e)
    e.add_argument("--save-table", default=None)
    e.set_defaults(run=bench_ensembles)
    f = sub.add_parser("failures", help="the full ensemble's failures where every member alone passes, in counts")
    _member_flags(f, n_cal=True)
    f.add_argument("--alpha", type=float, default=PAPER_ALPHA)
    f.add_argument("--window", type=int, default=10, help="steps before the failure whose releases are counted")
    f.add_argument("--trials", type=int, default=2000)
    _configuration_flags(f, modes=False)
    f.add_argument("--decompose", action="store_true", help="instead: which member's release and which member's "
                   "pi_safe, apart (hjcp.ensemble_failures.decompose)")
    f.set_defaults(run=bench_failures)
    g = sub.add_parser("actor-gap", help="how far each pi_safe is from maximising its own critic, near V = 0")
    g.add_argument("--members", required=True, help="folder of seed{S}.pt")
    g.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    g.add_argument("--states", type=int, default=500)
    g.add_argument("--controls", type=int, default=1024)
    g.add_argument("--near", type=float, default=2.0)
    g.add_argument("--threads", type=int, default=1)
    g.set_defaults(run=bench_actor_gap)
    t = sub.add_parser("time-to-quality", help="wall time to a good member: hjcp's DDPG against SB3's, same backup")
    t.add_argument("--seeds", type=int, nargs="+", default=[1])
    t.add_argument("--config", default="config.yaml",
                   help="workflow config whose highway recipe (with train:'s overrides) is the one raced")
    t.add_argument("--train", default="{}", help="JSON DDPGConfig overrides on top of it")
    t.add_argument("--target", type=float, default=0.90, help="quality to reach (success at violation <= bound)")
    t.add_argument("--max-violation", type=float, default=MAX_VIOLATION)
    t.add_argument("--eval-every", type=int, default=2500, help="updates between validations")
    t.add_argument("--n-cal", type=int, default=1000, help="held-out calibration trajectories per validation")
    t.add_argument("--trials", type=int, default=500, help="held-out trials per alpha per validation")
    t.add_argument("--cap", type=float, default=3.0, help="SB3's time limit, as a multiple of hjcp's")
    t.set_defaults(run=bench_time_to_quality)
    r = sub.add_parser("risk", help="risk-controlled alpha (Learn then Test) and its Phase 2 certificate")
    _member_flags(r, n_cal=True)
    r.add_argument("--alphas", type=float, nargs="+", default=list(CURVE_ALPHAS))
    r.add_argument("--epsilon", type=float, default=0.05, help="target trial violation rate")
    r.add_argument("--delta", type=float, default=0.05)
    r.add_argument("--trials", type=int, default=2000, help="selection trials")
    r.add_argument("--n-cert", type=int, default=2000, help="fresh certification trials")
    _configuration_flags(r)
    r.set_defaults(run=bench_risk)
    tr = sub.add_parser("train", help="a short training run of the config's recipe: its time and weights digest")
    tr.add_argument("--config", default="config.yaml",
                    help="workflow config whose highway recipe (with train:'s overrides) is trained")
    tr.add_argument("--updates", type=int, default=3000)
    tr.add_argument("--trials", type=int, default=200, help="trials and calibration trajectories per validation")
    tr.add_argument("--seed", type=int, default=1)
    tr.add_argument("--repeats", type=int, default=1)
    tr.add_argument("--threads", type=int, default=1)
    tr.set_defaults(run=bench_train)
    return parser


def commands() -> list[str]:
    """The benchmark subcommands, for ``hjcp --help``."""
    action = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return list(action.choices)


def main(argv=None) -> None:
    args = build_parser().parse_args(argv)
    args.run(args)


if __name__ == "__main__":
    main(sys.argv[1:])
