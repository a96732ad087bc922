"""pi_nom as a controller: the "nominal only" baseline of every table."""

from __future__ import annotations

import torch

from hjcp.core.protocols import NOMINAL, Controller, Decision


class NominalController(Controller):
    """pi_nom of ``env`` (its ``nominal_action``) as a controller; every step's source is NOMINAL."""

    def __init__(self, env):
        self.env = env

    def decide(self, x: torch.Tensor, rows: torch.Tensor | None = None) -> Decision:
        u = self.env.nominal_action(x)
        return Decision(u, torch.full(x.shape[:-1], NOMINAL, dtype=torch.long, device=x.device))

    def __repr__(self) -> str:
        return "NominalController()"
