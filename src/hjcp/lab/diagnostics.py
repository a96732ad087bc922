"""Diagnostics behind design choices: ``python -m hjcp.lab.diagnostics myopia | timeouts MEMBER``.

``myopia`` asks whether the discounted safety objective itself rewards
escaping. It takes the states where a member's filter handed control to
pi_safe in trials that then failed, optimises open-loop control sequences from
each of them by gradient ascent on the discounted return through the true
dynamics, and reports how often the best plan for each gamma still fails.

``timeouts`` asks how the trials that neither fail nor succeed end: where the
ego is after the last step, how fast it goes, and how its steps split between
pi_nom and pi_safe.
"""

from __future__ import annotations

import sys

import pandas as pd
import torch

from hjcp.systems.highway import STATE_NAMES, X_E, X_F, Y_E, Y_F, Y_L, Highway
from hjcp.safety.filters import SwitchingFilter
from hjcp.learn.member import load_member
from hjcp.core.device import pin_torch
from hjcp.core.rollout import Rollout, simulate
from hjcp.core.seeding import stream
from hjcp.pipeline.arguments import (Parser, add_member, add_threads, count, non_negative, probability,
                                     run_command)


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
    member = load_member(args.member)  # a bad file is named before any work
    pin_torch(args.threads)
    env = Highway()
    x = handover_states(env, member, args.q, args.trials, args.states)
    print(f"{len(x)} hand-over states of failed trials ({args.member}, q = {args.q:g})")
    for gamma in args.gammas:
        best_fails, escapable = best_plans(env, x, gamma)
        print(f"gamma {gamma:g}: the return-maximising plan fails from {best_fails.double().mean():.2f} of them; "
              f"some optimised plan escapes from {escapable.double().mean():.2f}")


def timeout_endings(out: Rollout) -> pd.DataFrame:
    """One row per timed-out trial of a recorded rollout: its first and last states, its share of steps on
    pi_safe and its policy switches; ``reversing`` (``v_e < 0`` at the end) and ``behind_front`` (the ego has
    not yet passed the front vehicle, ``y_e < y_f``) classify how it ended."""
    if out.states is None:
        raise ValueError("timeout_endings needs a rollout simulated with record=True")
    rows = out.timed_out.nonzero().squeeze(1)
    last = out.states[out.steps[rows], rows].double()
    first = out.states[0, rows].double()
    frame = pd.DataFrame({f"{name}_end": last[:, i].numpy() for i, name in enumerate(STATE_NAMES)})
    for i, name in enumerate(STATE_NAMES):
        frame[f"{name}_start"] = first[:, i].numpy()
    frame.insert(0, "trial", rows.numpy())
    frame["safe_fraction"] = out.safe_fraction[rows].double().numpy()
    frame["switches"] = out.switches[rows].numpy()
    frame["reversing"] = frame.v_e_end < 0
    frame["behind_front"] = frame.y_e_end < frame.y_f_end
    return frame


def front_passes(out: Rollout) -> pd.Series:
    """Per trial of a recorded rollout, ``x_e - x_f`` at the first state where the ego has drawn level with the
    front vehicle (``y_e >= y_f``): positive passes on its right. NaN where the ego never draws level."""
    if out.states is None:
        raise ValueError("front_passes needs a rollout simulated with record=True")
    level = out.states[:, :, Y_E] >= out.states[:, :, Y_F]
    first = level.double().argmax(0)
    trials = torch.arange(level.shape[1])
    offset = (out.states[first, trials, X_E] - out.states[first, trials, X_F]).double()
    return pd.Series(torch.where(level.any(0), offset, torch.nan).numpy(), name="pass_offset")


def first_handovers(out: Rollout, lookahead: int = 10) -> pd.DataFrame:
    """Per trial of a recorded rollout in which pi_safe ever acted: the state at its first step on pi_safe, the
    lateral vehicle's lead over the ego there (``y_l - y_e``), how far the ego's x moves in the next
    ``lookahead`` steps, and how the trial ended."""
    if out.states is None or out.sources is None:
        raise ValueError("first_handovers needs a rollout simulated with record=True")
    on_safe = out.sources >= 0
    trials = on_safe.any(0).nonzero().squeeze(1)
    first = on_safe[:, trials].double().argmax(0)
    at = out.states[first, trials].double()
    later = out.states[(first + lookahead).clamp(max=out.states.shape[0] - 1), trials].double()
    outcome = torch.where(out.violated[trials], 0, torch.where(out.success[trials], 1, 2))
    return pd.DataFrame({
        "trial": trials.numpy(), "step": first.numpy(),
        "x_e": at[:, X_E].numpy(), "x_f": at[:, X_F].numpy(),
        "front_gap": (at[:, Y_F] - at[:, Y_E]).numpy(), "lateral_lead": (at[:, Y_L] - at[:, Y_E]).numpy(),
        "x_e_moved": (later[:, X_E] - at[:, X_E]).numpy(),
        "outcome": pd.Categorical.from_codes(outcome.numpy(), ["violation", "success", "timeout"]),
    })


def timeouts(args) -> None:
    member = load_member(args.member)  # a bad file is named before any work
    pin_torch(args.threads)
    env = Highway()
    draw = env.hard_reset if args.starts == "hard" else env.sample_initial
    x0 = draw(args.trials, generator=stream("diagnostics", 0))
    out = simulate(env, SwitchingFilter(member, args.q, env=env), x0, record=True)
    endings = timeout_endings(out)
    n = len(out)
    print(f"{args.member} at q = {args.q:g} on {n} trials from the {args.starts} box: violation {out.violated.double().mean():.3f}, "
          f"success {out.success.double().mean():.3f}, timeouts {len(endings) / n:.3f}")
    if not endings.empty:
        print(f"of the {len(endings)} timeouts: reversing at the end {endings.reversing.mean():.2f}, ego still "
              f"behind the front vehicle {endings.behind_front.mean():.2f}, both {(endings.reversing & endings.behind_front).mean():.2f}; "
              f"median share of steps on pi_safe {endings.safe_fraction.median():.2f}, median switches "
              f"{endings.switches.median():.0f}")
        columns = ["x_f_start", "x_f_end", "y_f_end", "x_e_end", "y_e_end", "v_e_end", "theta_e_end"]
        quantiles = endings[columns].quantile([0.1, 0.5, 0.9]).T
        quantiles.columns = ["10%", "median", "90%"]
        print(quantiles.round(2).to_string())
    print(f"median x_f of all trials at the start: {float(x0[:, X_F].median()):.2f} (pi_nom steers to x = 1)")
    offsets = front_passes(out)
    passed = offsets.dropna()
    print(f"trials that draw level with the front vehicle: {len(passed)}; on its right {(passed > 0).mean():.2f}, "
          f"median |x_e - x_f| there {passed.abs().median():.2f}")
    centred = (x0[:, X_F] > args.centred_front).numpy()
    print(f"trials whose front vehicle starts at x_f > {args.centred_front:g} (in pi_nom's path): {int(centred.sum())}; "
          f"success {out.success.numpy()[centred].mean():.3f}, timeouts {out.timed_out.numpy()[centred].mean():.3f}, "
          f"violations {out.violated.numpy()[centred].mean():.3f}")
    handovers = first_handovers(out)
    handovers = handovers[centred[handovers.trial]]
    print("at the first step on pi_safe of those trials, medians by outcome (lateral_lead = y_l - y_e; "
          "x_e_moved over the next 10 steps):")
    print(handovers.groupby("outcome", observed=True)[["x_e", "x_f", "front_gap", "lateral_lead", "x_e_moved"]]
          .median().assign(trials=handovers.groupby("outcome", observed=True).size()).round(2).to_string())
    alongside = handovers.lateral_lead.abs() < args.alongside
    for label, rows in ((f"within {args.alongside:g}", handovers[alongside]),
                        (f"further than {args.alongside:g}", handovers[~alongside])):
        shares = rows.outcome.value_counts(normalize=True)
        print(f"  lateral vehicle {label} of the ego in y at that step: {len(rows)} trials; success "
              f"{shares.get('success', 0.0):.3f}, timeouts {shares.get('timeout', 0.0):.3f}, "
              f"violations {shares.get('violation', 0.0):.3f}")


def build_parser() -> Parser:
    parser = Parser(prog="hjcp diagnostics", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    p = sub.add_parser("myopia", help="does the discounted objective reward escaping?")
    add_member(p)
    p.add_argument("--q", type=non_negative, default=2.0, help="switching threshold (>= 0) of the member's filter")
    p.add_argument("--trials", type=count, default=2000)
    p.add_argument("--states", type=count, default=120)
    p.add_argument("--gammas", type=probability, nargs="+", default=[0.95, 0.99, 0.999], help="discounts in (0, 1)")
    add_threads(p, torch.get_num_threads())
    p.set_defaults(run=myopia)
    p = sub.add_parser("timeouts", help="how do the trials that neither fail nor succeed end?")
    add_member(p)
    p.add_argument("--q", type=non_negative, default=2.0, help="switching threshold (>= 0) of the member's filter")
    p.add_argument("--trials", type=count, default=2000)
    p.add_argument("--starts", choices=("trial", "hard"), default="trial",
                   help="initial states from the paper's trial box, or from Highway.hard_reset's box")
    p.add_argument("--centred-front", type=float, default=0.6,
                   help="also report the trials whose front vehicle starts at x_f above this")
    p.add_argument("--alongside", type=non_negative, default=2.0,
                   help="split those trials by whether |y_l - y_e| is below this at the first step on pi_safe")
    add_threads(p, torch.get_num_threads())
    p.set_defaults(run=timeouts)
    return parser


def main(argv=None) -> int:
    return run_command(build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
