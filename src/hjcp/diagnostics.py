"""Diagnostics behind design choices: ``python -m hjcp.diagnostics myopia MEMBER``.

``myopia`` asks whether the discounted safety objective itself rewards
escaping. It takes the states where a member's filter handed control to
pi_safe in trials that then failed, optimises open-loop control sequences from
each of them by gradient ascent on the discounted return through the true
dynamics, and reports how often the best plan for each gamma still fails.
"""

from __future__ import annotations

import argparse
import sys

import torch

from hjcp.env import Highway
from hjcp.filters import SwitchingFilter
from hjcp.member import load_member
from hjcp.rollout import simulate
from hjcp.seeding import stream


def handover_states(env: Highway, member, q: float, trials: int, limit: int) -> torch.Tensor:
    """For failed trials, the state at which the last stretch of pi_safe began."""
    x0 = env.sample_initial(trials, generator=stream("diagnostics", 0))
    out = simulate(env, SwitchingFilter(member, q, env=env), x0, record=True)
    states = []
    for j in out.violated.nonzero().squeeze(1)[:limit].tolist():
        t = int(out.steps[j]) - 1
        while t >= 0 and out.sources[t, j] >= 0:
            t -= 1
        states.append(out.states[t + 1, j])
    return torch.stack(states).double()


def discounted_return(margins: torch.Tensor, gamma: float) -> torch.Tensor:
    """The paper's recursion over a (T + 1, n) sequence of margins, ended by h at the last step.

    Unlike V*, it does not stop at the first failure, so that it stays differentiable in the
    controls; whether a plan failed is read from the margins, not from this value.
    """
    v = margins[-1]
    for t in range(margins.shape[0] - 2, -1, -1):
        v = (1 - gamma) * margins[t] + gamma * torch.minimum(margins[t], v)
    return v


def best_plans(env: Highway, x: torch.Tensor, gamma: float, horizon: int = 80, restarts: int = 6,
               iterations: int = 250, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """Per state, whether the best of ``restarts`` optimised plans fails, and whether any plan escapes."""
    n = x.shape[0]
    g = torch.Generator().manual_seed(seed)
    raw = (0.5 * torch.randn(n * restarts, horizon, 2, generator=g, dtype=x.dtype)).requires_grad_()
    opt = torch.optim.Adam([raw], lr=0.05)

    def rollout():
        state = x.repeat(restarts, 1)
        margins = [env.margin(state)]
        for t in range(horizon):
            state = env.step(state, torch.tanh(raw[:, t]))
            margins.append(env.margin(state))
        return torch.stack(margins)

    for _ in range(iterations):
        loss = -discounted_return(rollout(), gamma).sum()
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        margins = rollout()
        value = discounted_return(margins, gamma).view(restarts, n)
        failed = (margins <= 0).any(0).view(restarts, n)
        best = value.argmax(0)
        return failed[best, torch.arange(n)], (~failed).any(0)


def myopia(args) -> None:
    torch.set_num_threads(args.threads)
    env = Highway()
    member = load_member(args.member)
    x = handover_states(env, member, args.q, args.trials, args.states)
    print(f"{len(x)} hand-over states of failed trials ({args.member}, q = {args.q:g})")
    for gamma in args.gammas:
        best_fails, escapable = best_plans(env, x, gamma)
        print(f"gamma {gamma:g}: the return-maximising plan fails from {best_fails.double().mean():.2f} of them; "
              f"some optimised plan escapes from {escapable.double().mean():.2f}")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(prog="hjcp diagnostics", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("myopia", help="does the discounted objective reward escaping?")
    p.add_argument("member")
    p.add_argument("--q", type=float, default=2.0, help="switching threshold of the member's filter")
    p.add_argument("--trials", type=int, default=2000)
    p.add_argument("--states", type=int, default=120)
    p.add_argument("--gammas", type=float, nargs="+", default=[0.95, 0.99, 0.999])
    p.add_argument("--threads", type=int, default=torch.get_num_threads())
    p.set_defaults(run=myopia)
    args = parser.parse_args(argv)
    args.run(args)


if __name__ == "__main__":
    main(sys.argv[1:])
