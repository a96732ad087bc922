"""Phase 1 calibration set (paper Section 4.1.1): one visited state per trajectory and its V*."""

from __future__ import annotations

from typing import Callable

import pandas as pd
import torch

from hjcp.core.conformal import nonconformity_scores
from hjcp.core.protocols import Member
from hjcp.core.protocols import Env
from hjcp.safety.filters import SwitchingFilter
from hjcp.core.rollout import simulate


@torch.inference_mode()
def safe_return(
    env: Env, member: Member, x: torch.Tensor, gamma: float, horizon: int | None = None
) -> torch.Tensor:
    """V*(x): the discounted safety return of rolling pi_safe from each row of ``x``.

    ``V*(x_i) = (1 - gamma) h(x_i) + gamma min(h(x_i), V*(x_{i+1}))``, ended by
    the first failure state (``V* = h`` there) or, after ``horizon`` steps
    without failure, by ``V*(x_{i+H}) = V_theta(x_{i+H})``; ``horizon`` defaults to the
    system's trial length.
    """
    horizon = env.horizon if horizon is None else int(horizon)
    n = x.shape[0]
    margins = x.new_empty((horizon + 1, n))
    first_failure = torch.full((n,), horizon + 1, dtype=torch.long, device=x.device)
    state = x
    for t in range(horizon + 1):
        h = env.margin(state)
        margins[t] = h
        first_failure = torch.where((h <= 0) & (first_failure > horizon), t, first_failure)
        if t < horizon:
            if bool((first_failure <= t).all()):
                margins[t + 1 :] = 0.0  # never read: every trajectory has ended
                break
            state = env.step(state, member.action(state))
    tail = member.value(state) if bool((first_failure > horizon).any()) else x.new_zeros(n)

    v = tail
    for t in range(horizon, -1, -1):
        h = margins[t]
        backed_up = v if t == horizon else (1 - gamma) * h + gamma * torch.minimum(h, v)
        v = torch.where(first_failure == t, h, backed_up)
    return v


@torch.inference_mode()
def residuals_at(env: Env, members, x: torch.Tensor, horizon: int | None = None) -> torch.Tensor:
    """``(n, M)`` residuals ``V_j(x) - V*_j(x)`` at each row of ``x``, V* from each member's own pi_safe."""
    return torch.stack([m.value(x) - safe_return(env, m, x, m.gamma, horizon) for m in members], dim=1)


@torch.inference_mode()
def visited_states(env: Env, controller, n: int, *, initial_generator: torch.Generator,
                   pick_generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """``n`` trajectories of ``controller`` from ``initial_generator``'s states, and one visited state of each
    (the initial and the final one included) drawn uniformly with ``pick_generator``: ``(states, t)``."""
    x0 = env.sample_initial(int(n), generator=initial_generator)
    rollout = simulate(env, controller, x0, record=True)
    last = rollout.steps  # states 0..steps were visited
    u = torch.rand(int(n), generator=pick_generator, device=pick_generator.device, dtype=torch.float64)
    t = torch.minimum((u * (last + 1).to(u.device).double()).long(), last.to(u.device)).to(x0.device)
    return rollout.states[t, torch.arange(int(n), device=x0.device)], t


@torch.inference_mode()
def calibrate(
    env: Env,
    member: Member,
    n_cal: int,
    *,
    initial_generator: torch.Generator,
    pick_generator: torch.Generator,
    horizon: int | None = None,
    gamma: float | None = None,
    on_phase: Callable[[str], None] | None = None,
) -> pd.DataFrame:
    """The calibration table of one member: one row per calibration trajectory.

    1. ``n_cal`` initial states from ``initial_generator`` run the training-time
       switching rule (Algorithm 1 with ``q = 0``) under the task's rules;
    2. one visited state of each trajectory (the initial and the final one
       included) is drawn uniformly with ``pick_generator``;
    3. from it pi_safe runs for up to ``horizon`` steps, giving ``V*``;
    4. the score is ``max(0, V_theta - V*)``.

    ``gamma`` defaults to the member's own. Columns: ``trajectory``, ``t``, the
    state coordinates (``env.state_names``), ``v_theta``, ``v_star``, ``score``.
    ``on_phase`` hears of steps 1-2 and of step 3 as each ends (a job's progress).
    """
    if int(n_cal) != n_cal or n_cal < 1:
        raise ValueError(f"n_cal must be a positive integer, got {n_cal!r}")
    gamma = float(member.gamma if gamma is None else gamma)
    picked, t = visited_states(env, SwitchingFilter(member, 0.0, env=env), int(n_cal),
                               initial_generator=initial_generator, pick_generator=pick_generator)
    if on_phase is not None:
        on_phase(f"{int(n_cal)} trajectories of Algorithm 1 at q = 0, one state picked from each")
    trials = torch.arange(int(n_cal), device=picked.device)
    v_theta = member.value(picked)
    v_star = safe_return(env, member, picked, gamma, horizon)
    score = nonconformity_scores(v_theta, v_star)
    if on_phase is not None:
        on_phase("V* rolled out under pi_safe from each picked state")

    table = pd.DataFrame({"trajectory": trials.cpu().numpy(), "t": t.cpu().numpy()})
    for j, name in enumerate(env.state_names):
        table[name] = picked[:, j].double().cpu().numpy()
    table["v_theta"] = v_theta.double().cpu().numpy()
    table["v_star"] = v_star.double().cpu().numpy()
    table["score"] = score.double().cpu().numpy()
    return table


CALIBRATION_STREAMS = ("calibration", "calibration-pick")
COVERAGE_STREAMS = ("coverage-calibration", "coverage-pick")  # the audit's fresh calibration-like states


def calibrate_seeded(env: Env, member: Member, n_cal: int, seed: int, *, horizon: int | None = None,
                     streams: tuple[str, str] = CALIBRATION_STREAMS, on_phase=None) -> pd.DataFrame:
    """``calibrate`` on member ``seed``'s named streams: ``(initial states, picks)``."""
    from hjcp.core.seeding import stream

    device = getattr(member, "device", "cpu")
    initial, pick = streams
    return calibrate(env, member, n_cal, initial_generator=stream(initial, seed, device=device),
                     pick_generator=stream(pick, seed, device=device), horizon=horizon, on_phase=on_phase)
