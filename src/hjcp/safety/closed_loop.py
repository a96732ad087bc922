"""Closed-loop calibration: the quantile from the states at which the deployed filter releases pi_nom.

Lemma 1 covers states drawn like the calibration set, one visited state of a
q = 0 switching trajectory. The filter applies its bound elsewhere: at
``x_next = f(x, pi_nom(x))`` on the steps where the bound released pi_nom.
Write ``P_q`` for the law of that state when the filter is deployed at
threshold ``q`` (multiplier ``q`` of the scales ``sigma_j`` for an ensemble):
one trial from the system's initial law, one of its nominal steps drawn
uniformly, the state after it. This module calibrates on ``P_q`` itself:

1. ``q_0``: the open-loop quantile (the paper's, or the joint mode's multiplier);
2. ``q_{k+1}``: the split-conformal quantile at alpha of the scores at
   ``trials`` fresh draws from ``P_{q_k}``; stop once ``|q_{k+1} - q_k| <=
   tolerance * q_k`` or after ``max_iterations``;
3. the deployed ``q_hat``: the quantile at alpha of ``final_trials`` fresh
   draws from ``P_{q_K}``, ``q_K`` the last iterate.

The score of a state is ``max(0, max_j (V_j - V*_j) / sigma_j)``, ``V*_j`` from
member j's own pi_safe: for one member it is the paper's score, for an
ensemble every member's bound at once, so the bound that released pi_nom is
covered whenever the score is.

**The guarantee.** The final scores are i.i.d. draws from ``P_{q_K}`` (the
trials are independent, and a trial without a nominal step gives none), so
Lemma 1 holds exactly for them: a fresh state ``x ~ P_{q_K}`` has
``V*_j(x) >= V_j(x) - sigma_j q_hat`` for every j with probability at least
``1 - alpha``, over the final stream and ``x``. The filter is deployed at
``q_hat``, whose release law is ``P_{q_hat}``; the two differ by the last
step ``q_hat - q_K``, which the fixed point makes small but not zero, and the
coverage audit's (b) measures the deployed law directly.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from hjcp.core.conformal import conformal_quantile
from hjcp.core.protocols import NOMINAL


@dataclass(frozen=True)
class ClosedLoopSettings:
    """How many release states each iteration draws, how many iterations at most, when the iterates count as
    a fixed point, and how many release states the deployed quantile comes from."""

    trials: int = 1000
    max_iterations: int = 4
    tolerance: float = 0.02
    final_trials: int = 2000

    def __post_init__(self):
        for name in ("trials", "max_iterations", "final_trials"):
            value = getattr(self, name)
            if int(value) != value or value < 1:
                raise ValueError(f"closed-loop {name} must be a positive integer, got {value!r}")
        if not 0 <= self.tolerance < 1:
            raise ValueError(f"closed-loop tolerance must be in [0, 1), got {self.tolerance!r}")


@dataclass(frozen=True)
class Iterate:
    q: float  # the threshold deployed on this iteration's stream
    states: int  # release states it gave (trials with at least one nominal step)
    next_q: float  # the quantile at alpha of their scores


@dataclass(frozen=True)
class ClosedLoopCalibration:
    q_hat: float  # the deployed multiplier
    iterates: tuple[Iterate, ...]
    converged: bool
    final_q: float  # q_K, the threshold of the final stream
    final_states: int


def pick_release_steps(sources: torch.Tensor, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """Per trial with a nominal step, one of its nominal steps drawn uniformly: ``(trials, steps)``.

    ``sources`` is a recorded rollout's ``(horizon, n)`` acting policies (``ENDED`` steps are not nominal)."""
    nominal = sources == NOMINAL
    counts = nominal.sum(0)
    trials = (counts > 0).nonzero().squeeze(1)
    u = torch.rand(trials.numel(), generator=generator, device=generator.device, dtype=torch.float64)
    pick = (u * counts[trials].double().to(u.device)).long().to(sources.device)  # the pick-th nominal step
    rank = nominal[:, trials].long().cumsum(0) - 1
    steps = ((rank == pick[None]) & nominal[:, trials]).float().argmax(0)
    return trials, steps


@torch.inference_mode()
def release_states(env, controller, x0: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """Draws from the release law of ``controller`` deployed from ``x0``: the state after one uniformly drawn
    nominal step of each trial that has one."""
    from hjcp.core.rollout import simulate

    out = simulate(env, controller, x0, record=True)
    trials, steps = pick_release_steps(out.sources, generator)
    return out.states[steps + 1, trials]


@torch.inference_mode()
def simultaneous_scores(env, members: Sequence, scales: Sequence[float], x: torch.Tensor,
                        horizon: int | None = None) -> np.ndarray:
    """``max(0, max_j (V_j(x) - V*_j(x)) / sigma_j)`` per row of ``x``."""
    from hjcp.safety.calibration import safe_return

    if x.shape[0] == 0:
        return np.zeros(0)
    r = torch.stack([(m.value(x) - safe_return(env, m, x, m.gamma, horizon)) / float(s)
                     for m, s in zip(members, scales)], dim=1)
    return r.max(dim=1).values.clamp(min=0).double().cpu().numpy()


def closed_loop_calibration(env, make_filter: Callable[[float], object], members: Sequence, scales: Sequence[float],
                            alpha: float, q0: float, settings: ClosedLoopSettings,
                            generators: Callable[[str, int], tuple[torch.Generator, torch.Generator]],
                            horizon: int | None = None) -> ClosedLoopCalibration:
    """The fixed-point iteration and the final quantile of the module docstring.

    ``make_filter(q)`` is the filter deployed at multiplier ``q``; ``generators(stage, k)`` gives the
    ``(initial states, step pick)`` generators of iteration ``k`` (``stage`` ``"iterate"``) or of the final
    stream (``"final"``, ``k = 0``), every one a stream of its own."""
    def quantile_at(q: float, stage: str, k: int, n: int) -> tuple[float, int]:
        if math.isinf(q):  # the bound is -inf everywhere: pi_nom is never released, nothing to calibrate
            return q, 0
        initial, pick = generators(stage, k)
        x0 = env.sample_initial(int(n), generator=initial)
        x = release_states(env, make_filter(q), x0, pick)
        if x.shape[0] == 0:
            return q, 0  # no release at q: no state to cover, so q stands
        return float(conformal_quantile(simultaneous_scores(env, members, scales, x, horizon), alpha)), int(x.shape[0])

    q, iterates, converged = float(q0), [], False
    for k in range(settings.max_iterations):
        next_q, n_states = quantile_at(q, "iterate", k, settings.trials)
        iterates.append(Iterate(q=q, states=n_states, next_q=next_q))
        step = abs(next_q - q) if not (math.isinf(next_q) and math.isinf(q)) else 0.0
        q = next_q
        if n_states == 0 or step <= settings.tolerance * abs(iterates[-1].q):
            converged = True
            break
    q_hat, final_states = quantile_at(q, "final", 0, settings.final_trials)
    return ClosedLoopCalibration(q_hat=q_hat, iterates=tuple(iterates), converged=converged, final_q=q,
                                 final_states=final_states)


def alpha_key(alpha: float) -> int:
    """An alpha as a stream key: its value in millionths, so that each alpha of a grid has streams of its own."""
    return int(round(float(alpha) * 1_000_000))


def closed_loop_quantiles(env, members: dict, alphas: Sequence[float], settings: ClosedLoopSettings, *,
                          mode: str = "closed_loop", scores=None, joint=None, horizon: int | None = None,
                          device="cpu") -> dict[float, dict]:
    """alpha -> the quantile record (``hjcp.safety.modes.closed_loop_record``) of one member (``members`` holds
    one, with its calibration ``scores``) or of an ensemble (several, with the joint mode's ``joint``: its
    scales, and its multiplier as ``q_0``). The ensemble is deployed with ``multiple``, the paper's strategy."""
    from hjcp.core.seeding import stream
    from hjcp.safety.filters import EnsembleFilter, SwitchingFilter
    from hjcp.safety.modes import closed_loop_record

    seeds = list(members)
    ordered = [members[s] for s in seeds]
    if len(seeds) == 1:
        if scores is None:
            raise ValueError("a member's closed-loop calibration starts from its calibration scores")
        (member,) = ordered
        scales = [1.0]
        start = lambda alpha: conformal_quantile(scores, alpha)  # noqa: E731
        make = lambda q: SwitchingFilter(member, q, env=env)  # noqa: E731
        name, key = "closed-loop-member", int(seeds[0])
    else:
        if joint is None:
            raise ValueError("an ensemble's closed-loop calibration takes the joint mode's scales and multiplier")
        scales = [float(s) for s in joint.sigma]
        start = lambda alpha: conformal_quantile(joint.scores, alpha)  # noqa: E731
        make = lambda q: EnsembleFilter(ordered, [s * q for s in scales], "multiple", env=env)  # noqa: E731
        name, key = "closed-loop-ensemble", sum(1 << int(s) for s in seeds)

    records = {}
    for alpha in alphas:
        def generators(stage, k, alpha=alpha):
            keys = (key, k, alpha_key(alpha))
            return (stream(f"{name}-{stage}", *keys, device=device),
                    stream(f"{name}-{stage}-pick", *keys, device=device))

        result = closed_loop_calibration(env, make, ordered, scales, alpha, float(start(alpha)), settings, generators,
                                         horizon)
        records[float(alpha)] = closed_loop_record(mode, seeds, scales, result, alpha)
    return records
