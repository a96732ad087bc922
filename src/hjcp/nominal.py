"""pi_nom as a controller: the "nominal only" baseline of every table.

The highway's pi_nom itself (``nominal_action``) lives with its dynamics in
``hjcp.env``; it is re-exported here beside the controller that runs it.
"""

from __future__ import annotations

import torch

from hjcp.controller import NOMINAL, Controller, Decision
from hjcp.env import nominal_action, wrap_angle  # noqa: F401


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
