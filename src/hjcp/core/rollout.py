"""Batched trials under the task's rules, with per-trial outcomes."""

from __future__ import annotations

from dataclasses import dataclass

import pandas as pd
import torch

from hjcp.core.protocols import NOMINAL, Controller
from hjcp.core.protocols import Env

ENDED = -2  # source code recorded for the steps after a trial ended


class NonFiniteStateError(RuntimeError):
    """A trial reached a NaN or infinite state: neither a failure nor a success, so no outcome can be counted."""


def _check_finite(x: torch.Tensor, controller, t: int) -> None:
    bad = ~torch.isfinite(x).all(dim=-1)
    if bool(bad.any()):
        where = "in the initial states" if t == 0 else f"after step {t}"
        raise NonFiniteStateError(
            f"{controller!r}: {int(bad.sum())} trial(s) have a non-finite state {where}; a NaN or infinite control "
            "(a diverged member?) cannot be counted as a failure, a success or a timeout")


@dataclass
class Rollout:
    """Per-trial outcomes of ``simulate``; every tensor has the batch size as its first dimension.

    ``steps`` counts the controls applied. ``margin_min`` is Theorem 1's
    ``J = min_t h(x_t)`` over the states the trial visited, the initial one
    included. ``safe_steps`` counts steps on which a learned pi_safe acted and
    ``switches`` the steps whose acting policy differs from the step before.
    ``states`` (``(horizon + 1, n, 10)``) and ``sources`` (``(horizon, n)``)
    are kept only when asked for; after a trial ends its state repeats and
    its source is ``ENDED``.
    """

    violated: torch.Tensor
    success: torch.Tensor
    timed_out: torch.Tensor
    steps: torch.Tensor
    margin_min: torch.Tensor
    safe_steps: torch.Tensor
    switches: torch.Tensor
    states: torch.Tensor | None = None
    sources: torch.Tensor | None = None

    def __len__(self) -> int:
        return self.violated.shape[0]

    @property
    def safe_fraction(self) -> torch.Tensor:
        """Per trial, the fraction of its steps on a safe policy (0 for a trial with no steps)."""
        return self.safe_steps / self.steps.clamp(min=1)

    def to_frame(self) -> pd.DataFrame:
        """One row per trial."""
        return pd.DataFrame(
            {
                "trial": range(len(self)),
                "violated": self.violated.cpu().numpy(),
                "success": self.success.cpu().numpy(),
                "timed_out": self.timed_out.cpu().numpy(),
                "steps": self.steps.cpu().numpy(),
                "margin_min": self.margin_min.double().cpu().numpy(),
                "safe_steps": self.safe_steps.cpu().numpy(),
                "safe_fraction": self.safe_fraction.double().cpu().numpy(),
                "switches": self.switches.cpu().numpy(),
            }
        )


@torch.inference_mode()
def simulate(
    env: Env,
    controller: Controller,
    x0: torch.Tensor,
    horizon: int | None = None,
    *,
    record: bool = False,
) -> Rollout:
    """Run one trial per row of ``x0`` under the task's rules.

    A trial is a violation as soon as a visited state (the initial one
    included) has ``h <= 0``, a success when ``y_e >= goal_y`` is reached
    first, and timed out when neither happens within ``horizon`` steps
    (default: the environment's). Ended trials are left out of all later
    computation and the loop stops once all have ended. Pass the same ``x0``
    to every controller compared (common random numbers). A non-finite state
    raises ``NonFiniteStateError``: it would otherwise count as a timeout.
    """
    horizon = env.horizon if horizon is None else int(horizon)
    n = x0.shape[0]
    device = x0.device
    controller.reset(n)

    x = x0.clone()
    _check_finite(x, controller, 0)
    h = env.margin(x)
    margin_min = h.clone()
    violated = h <= 0
    success = ~violated & env.reached_goal(x)
    done = violated | success
    steps = torch.zeros(n, dtype=torch.long, device=device)
    safe_steps = torch.zeros(n, dtype=torch.long, device=device)
    switches = torch.zeros(n, dtype=torch.long, device=device)
    previous = torch.full((n,), NOMINAL, dtype=torch.long, device=device)
    states = sources = None
    if record:
        states = x.new_empty((horizon + 1, n, x.shape[1]))
        states[0] = x
        sources = torch.full((horizon, n), ENDED, dtype=torch.long, device=device)

    for t in range(horizon):
        alive = (~done).nonzero().squeeze(1)
        if alive.numel() == 0:
            if record:
                states[t + 1 :] = x
            break
        decision = controller.decide(x[alive], alive)
        x_alive = env.step(x[alive], decision.action)
        _check_finite(x_alive, controller, t + 1)
        x[alive] = x_alive
        h_alive = env.margin(x_alive)

        steps[alive] += 1
        margin_min[alive] = torch.minimum(margin_min[alive], h_alive)
        failed = h_alive <= 0
        violated[alive] = failed
        success[alive] = ~failed & env.reached_goal(x_alive)
        done[alive] = violated[alive] | success[alive]

        source = decision.source
        safe_steps[alive] += (source != NOMINAL).long()
        if t > 0:
            switches[alive] += (source != previous[alive]).long()
        previous[alive] = source
        if record:
            states[t + 1] = x
            sources[t, alive] = source

    return Rollout(
        violated=violated,
        success=success,
        timed_out=~done,
        steps=steps,
        margin_min=margin_min,
        safe_steps=safe_steps,
        switches=switches,
        states=states,
        sources=sources,
    )


def first_failing(env: Env, controller: Controller, candidates: torch.Tensor) -> torch.Tensor:
    """The first row of ``candidates`` from which ``controller`` fails, as a batch of one (the first row if none
    fails): the scene that Fig. 4 and the value slice show, the case a filter is for."""
    failing = simulate(env, controller, candidates).violated.nonzero().squeeze(1)
    return candidates[failing[:1]] if failing.numel() else candidates[:1]
