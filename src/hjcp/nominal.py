"""The hand-designed nominal controller pi_nom: drives forward, ignores the other vehicles."""

from __future__ import annotations

import math

import torch

from hjcp.controller import NOMINAL, Controller, Decision
from hjcp.env import THETA_E, V_E, X_E


def wrap_angle(a: torch.Tensor) -> torch.Tensor:
    """Wrap angles to ``[-pi, pi)``."""
    return torch.remainder(a + math.pi, 2 * math.pi) - math.pi


def nominal_action(x: torch.Tensor) -> torch.Tensor:
    """pi_nom(x), batched over the leading dimensions.

    Returns the normalised control ``(u0, u1)`` in ``[-1, 1]^2``: ``u0`` is the
    acceleration command and ``u1`` the steering (angular velocity) command;
    the environment multiplies both by 2. Positive ``u1`` turns left
    (``theta_e`` grows, towards ``-x``).

    The rules, in order:

    1. heading error ``e = wrap(pi/2 - (theta_e mod 2 pi))``; steer
       ``clip(0.5 e, -0.5, 0.5)``, at least 0.5 when ``theta_e < pi/4`` and at
       most -0.5 when ``theta_e > 3 pi/4``;
    2. near the left edge (``x_e < 0.2``) steer at most -0.8, near the right
       edge (``x_e > 1.8``) at least 0.8, else pull towards the centre:
       ``clip(steer - 0.2 (1 - x_e), -0.5, 0.5)``;
    3. speed: 0.8 when ``v_e < 0.5`` and aligned (``|e| < 0.3``), -0.5 when
       ``v_e > 3``, else when not aligned -0.3 (``v_e > 1``) or 0.1, else
       ``clip(0.5 (2 - v_e), -0.5, 0.5)``;
    4. within 0.3 of either edge the acceleration is capped at 0.2;
    5. both outputs are clipped to ``[-1, 1]``.
    """
    x_e = x[..., X_E]
    v_e = x[..., V_E]
    theta = x[..., THETA_E]
    e = wrap_angle(math.pi / 2 - torch.remainder(theta, 2 * math.pi))

    steer = (0.5 * e).clamp(-0.5, 0.5)
    steer = torch.where(theta < math.pi / 4, steer.clamp(min=0.5), steer)
    steer = torch.where(theta > 3 * math.pi / 4, steer.clamp(max=-0.5), steer)

    centred = (steer - 0.2 * (1.0 - x_e)).clamp(-0.5, 0.5)
    steer = torch.where(
        x_e < 0.2, steer.clamp(max=-0.8), torch.where(x_e > 1.8, steer.clamp(min=0.8), centred)
    )

    aligned = e.abs() < 0.3
    cruise = (0.5 * (2.0 - v_e)).clamp(-0.5, 0.5)
    misaligned = torch.where(v_e > 1.0, torch.full_like(v_e, -0.3), torch.full_like(v_e, 0.1))
    accel = torch.where(
        (v_e < 0.5) & aligned,
        torch.full_like(v_e, 0.8),
        torch.where(v_e > 3.0, torch.full_like(v_e, -0.5), torch.where(aligned, cruise, misaligned)),
    )
    near_edge = (x_e < 0.3) | (x_e > 1.7)
    accel = torch.where(near_edge, accel.clamp(max=0.2), accel)

    return torch.stack((accel, steer), dim=-1).clamp(-1.0, 1.0)


class NominalController(Controller):
    """pi_nom of ``env`` (default: the highway's) as a controller: the "nominal only" baseline.

    Every step's source is NOMINAL.
    """

    def __init__(self, env=None):
        self.env = env

    def decide(self, x: torch.Tensor, rows: torch.Tensor | None = None) -> Decision:
        u = nominal_action(x) if self.env is None else self.env.nominal_action(x)
        return Decision(u, torch.full(x.shape[:-1], NOMINAL, dtype=torch.long, device=x.device))

    def __repr__(self) -> str:
        return "NominalController()"
