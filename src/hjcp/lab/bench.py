"""Performance benchmarks: ``python -m hjcp.lab.bench rollout | ddpg | train`` (or ``hjcp bench ...``).

These measure; they never assert. Every ratio is of two numbers measured in
the same run, and repeated timings are reported as medians. The research
probes, which measure what the members and filters do, are ``hjcp.lab.probes``.
"""

from __future__ import annotations

import statistics
import sys
import time

import torch
from torch.utils.flop_counter import FlopCounterMode

from hjcp.core.device import pin_torch
from hjcp.lab import subcommands
from hjcp.pipeline.arguments import (Parser, add_threads, checked_recipe, count, existing_file, probability,
                                     read_config, run_command, seed)
from hjcp.core.rollout import simulate
from hjcp.core.seeding import stream
from hjcp.learn.member import DDPGMember, build_networks
from hjcp.safety.filters import EnsembleFilter
from hjcp.safety.strategies import STRATEGIES
from hjcp.systems.highway import Highway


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
    pin_torch(args.threads)
    env = Highway()
    members = random_members(args.ensemble_size, args.hidden, env)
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
    print(f"setup: {args.ensemble_size}-member '{args.strategy}' ensemble, {'x'.join(map(str, args.hidden))} MLPs, "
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
        raise SystemExit("python -m hjcp.lab.bench ddpg needs the bench extra: pip install -e '.[bench]'")
    import numpy as np

    from hjcp.learn.config import DDPGConfig
    from hjcp.learn.ddpg import train

    pin_torch(args.threads)
    hidden = list(args.hidden)

    def ours() -> float:
        cfg = DDPGConfig(hidden_sizes=hidden, batch_size=args.batch_size, total_updates=args.updates,
                         warmup_steps=max(1, args.batch_size // 64), eval_every=args.updates, eval_trials=50,
                         log_every=args.updates, threads=args.threads)
        start = time.perf_counter()
        train(cfg, seed=0, env=Highway(), log=lambda line: None)
        return time.perf_counter() - start

    def sb3() -> float:
        # SB3 maximises a discounted sum of rewards (here h), not the HJ backup: this measures the training
        # machinery on the same environment, not the objective.
        from hjcp.systems.highway.gym import HighwayEnv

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


def highway_recipe(path) -> dict:
    """The highway's recipe in the workflow config at ``path`` (its ``recipes.highway`` with ``train:``'s
    overrides): what the benchmarks that train on the highway run. A config of another system is refused."""
    from hjcp.core.schema import ConfigError
    from hjcp.pipeline.config import running_system

    config = read_config([path])
    system = running_system(config)
    if system != "highway":
        raise ConfigError(f"--config {path}: env.system is {system!r}, but this benchmark trains on the highway")
    return checked_recipe(config, [path])


def bench_train(args) -> None:
    """A short training run of a config's highway recipe: its time, and a digest of the weights it ends with.

    The recipe is ``highway_recipe``'s with ``--updates`` updates, a curve validation every third of them
    (``--trials`` trials, as many calibration trajectories) and 50 warm-up steps. The digest is the
    SHA-256 of the actor's and the critic's tensors: a change that must not change the numbers (a faster
    update, say) must leave it as it was, on the same machine and torch.
    """
    import dataclasses
    import hashlib

    from hjcp.learn.config import DDPGConfig
    from hjcp.pipeline.train_member import fit

    recipe = highway_recipe(args.config)
    # A fixed count of updates, so that the time measures updates and the digest compares like with like: the
    # recipe's stop rule is off.
    recipe.update(total_updates=args.updates, eval_every=max(1, args.updates // 3), eval_trials=args.trials,
                  eval_calibration=args.trials, warmup_steps=50, stop_quality=None, select_after=0.3)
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
    if args.flops:
        # One more run, untimed, under torch's FLOP counter (which slows it): the floating-point work of the run
        # above, every matmul of the updates, their backward passes and the validations included.
        with FlopCounterMode(display=False) as counter:
            fit(cfg, args.seed, env=Highway(), log=lambda line: None)
        flops = counter.get_total_flops()
        torch.set_num_threads(args.threads)
        peak = matmul_peak()
        achieved = flops / wall / 1e9
        print(f"learner: {flops / 1e9:.0f} GFLOP counted by FlopCounterMode ({flops / args.updates / 1e9:.3f} per "
              f"update), {achieved:.1f} GFLOP/s; matmul peak {peak:.1f} GFLOP/s (2048^3 fp32, {args.threads} "
              f"thread(s)); achieved/peak {achieved / peak:.0%}, so at most {peak / achieved:.2f}x faster at peak")


def build_parser() -> Parser:
    parser = Parser(prog="hjcp bench", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    p = sub.add_parser("rollout", help="batched filter rollouts against a per-trial Python loop")
    p.add_argument("--ensemble-size", type=count, default=5, help="random members in the benchmarked ensemble")
    p.add_argument("--hidden", type=count, nargs="+", default=[256, 256])
    p.add_argument("--strategy", default="multiple", choices=list(STRATEGIES))
    p.add_argument("--trials", type=count, default=10_000)
    p.add_argument("--loop-trials", type=count, default=20)
    p.add_argument("--repeats", type=count, default=5)
    p.add_argument("--switch-share", type=probability, default=0.2,
                   help="share of steps in (0, 1) on which pi_safe should act; sets the random members' quantiles")
    add_threads(p, torch.get_num_threads())
    p.set_defaults(run=bench_rollout)
    d = sub.add_parser("ddpg", help="hjcp's DDPG against Stable-Baselines3's on the same environment")
    d.add_argument("--updates", type=count, default=3000)
    d.add_argument("--hidden", type=count, nargs="+", default=[256, 256])
    d.add_argument("--batch-size", type=count, default=256)
    d.add_argument("--repeats", type=count, default=3)
    add_threads(d, 1)
    d.set_defaults(run=bench_ddpg)
    tr = sub.add_parser("train", help="a short training run of the config's recipe: its time and weights digest")
    tr.add_argument("--config", type=existing_file, default="config.yaml",
                    help="workflow config whose highway recipe (with train:'s overrides) is trained")
    tr.add_argument("--updates", type=count, default=3000)
    tr.add_argument("--trials", type=count, default=200, help="trials and calibration trajectories per validation")
    tr.add_argument("--seed", type=seed, default=1)
    tr.add_argument("--repeats", type=count, default=1)
    tr.add_argument("--flops", action="store_true",
                    help="also count the run's FLOPs (one more run) and print the learner's share of the matmul peak")
    add_threads(tr, 1)
    tr.set_defaults(run=bench_train)
    return parser


def commands() -> list[str]:
    return subcommands(build_parser())


def main(argv=None) -> int:
    return run_command(build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
