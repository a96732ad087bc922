"""Fig. 4's trials: one initial state on which pi_nom alone fails, run under each controller with its path kept.

The figure (``hjcp.report.figures.scene.environment``) only draws what ``scene_runs`` returns.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np


def scene_runs(env, controllers: Mapping[str, object], candidates) -> tuple[np.ndarray, dict]:
    """Fig. 4's trials: the first candidate initial state on which pi_nom alone fails (the case a filter is
    for; the first candidate if none fails), run under each titled controller. ``controllers`` starts with
    pi_nom. Returns ``x0`` and ``runs`` as ``hjcp.report.figures.scene.environment`` takes them."""
    from hjcp.core.rollout import first_failing, simulate

    x0 = first_failing(env, next(iter(controllers.values())), candidates)
    runs = {}
    for title, ctrl in controllers.items():
        out = simulate(env, ctrl, x0, record=True)
        verdict = "violation" if out.violated.item() else "success" if out.success.item() else "timed out"
        runs[f"{title}\n{verdict} after {out.steps.item()} steps"] = (
            out.states[:, 0].cpu().numpy(), out.sources[:, 0].cpu().numpy(), int(out.steps.item()))
    return x0[0].cpu().numpy(), runs
