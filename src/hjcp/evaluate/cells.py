"""Evaluation cells (alpha x controller) and their interval summaries; Phase 2 is ``hjcp.evaluate.certification``.

Controllers are named by the grammar of ``hjcp.evaluate.names``, so that a
file name says what ran, and built by ``hjcp.evaluate.controllers``.
"""

from __future__ import annotations

import os
from collections.abc import Mapping

import numpy as np
import pandas as pd

from hjcp.core.conformal import wilson_interval
from hjcp.core.progress import Progress
from hjcp.evaluate.names import ControllerSpec, parse_controller
from hjcp.evaluate.trials import TrialSet

# Summaries need no torch (the Snakefile imports this module); the functions that build and run controllers
# import it when called.


# -- cells -------------------------------------------------------------------------------------------

def run_named(spec: ControllerSpec, simulate, *args, **kwargs):
    """``simulate(*args, **kwargs)``, with the controller's workflow name in a non-finite-state error."""
    from hjcp.core.rollout import NonFiniteStateError

    try:
        return simulate(*args, **kwargs)
    except NonFiniteStateError as exc:
        raise NonFiniteStateError(f"controller {spec.name}: {exc}") from None


def run_cell(
    controller_name: str,
    member_paths: Mapping[int, str | os.PathLike],
    quantile_paths: Mapping[int, str | os.PathLike],
    *,
    trials: TrialSet,
    alpha: float | None,
    env_options: dict | None = None,
    device: str = "cpu",
) -> pd.DataFrame:
    """Per-trial outcomes of one cell on ``trials`` (``TrialSet.evaluation``, or ``TrialSet.selection`` for
    the disjoint trials on which Table 2 chooses its best member)."""
    (frame,) = run_cells(controller_name, member_paths, {alpha: quantile_paths}, trials=trials,
                         env_options=env_options, device=device)
    return frame


def run_cells(
    controller_name: str,
    member_paths: Mapping[int, str | os.PathLike],
    quantile_paths_by_alpha: Mapping[float | None, object],
    *,
    trials: TrialSet,
    env_options: dict | None = None,
    device: str = "cpu",
    deployed: bool = False,
) -> list:
    """One controller's cells at several alphas (``alpha -> quantile_paths`` as ``run_cell`` takes them), in
    that order: the members are loaded once and every alpha runs on the same trials, so each frame is the
    one ``run_cell`` gives for its alpha, byte for byte. This is the workflow's evaluate job: one process per
    controller rather than per cell spares a torch start-up (about 2 s) per cell.

    With ``deployed=True`` each item is ``(frame, states)`` instead, ``states`` being the cell's coverage (b)
    states (``hjcp.evaluate.coverage.pick_deployment_states``, one fresh pick stream per cell) as a frame; recording
    the rollout changes none of its outcomes."""
    from hjcp.core.rollout import simulate
    from hjcp.core.seeding import stream
    from hjcp.evaluate.controllers import build_controller, load_members, read_quantiles
    from hjcp.evaluate.coverage import PICK_STREAM, pick_deployment_states

    spec = parse_controller(controller_name)
    if deployed and spec.kind == "nominal":
        raise ValueError("pi_nom alone releases no bound: it has no coverage (b) states")
    env, members = load_members(member_paths, env_options, device)
    x0 = trials.initial_states(env, device)
    items = []
    progress = Progress(len(quantile_paths_by_alpha), f"evaluate {controller_name}", "cells", every_s=0)
    for alpha, quantile_paths in quantile_paths_by_alpha.items():
        controller = build_controller(spec, members, read_quantiles(spec, quantile_paths, alpha), env)
        out = run_named(spec, simulate, env, controller, x0, record=deployed)
        frame = outcome_frame(spec, out, alpha)
        if deployed:
            states = pick_deployment_states(controller, out, stream(PICK_STREAM, *trials.keys, device=device))
            items.append((frame, states.to_frame(spec.members)))
        else:
            items.append(frame)
        at = "pi_nom" if alpha is None else f"alpha {alpha:g}"
        progress.advance(note=f"{at}: {int(frame.violated.sum())} of {len(frame)} trials violated")
    progress.close()
    return items


def outcome_frame(spec: ControllerSpec, out, alpha: float | None) -> pd.DataFrame:
    """A rollout's per-trial outcomes as one cell's rows, named by the controller and its alpha."""
    frame = out.to_frame()
    frame.insert(0, "controller", spec.name)
    frame.insert(1, "kind", spec.kind)
    frame.insert(2, "members", spec.members_label)
    frame.insert(3, "strategy", spec.strategy)
    frame.insert(4, "alpha", np.nan if alpha is None else float(alpha))
    return frame


def summarize(trials: pd.DataFrame, confidence: float = 0.95) -> pd.DataFrame:
    """One row per (controller, alpha) cell: counts, rates with Wilson intervals, safe-step share."""
    rows = []
    keys = ["controller", "kind", "members", "strategy", "alpha"]
    for key, cell in trials.groupby(keys, dropna=False, sort=False):
        n = len(cell)
        v, s, t = int(cell.violated.sum()), int(cell.success.sum()), int(cell.timed_out.sum())
        v_lo, v_hi = wilson_interval(v, n, confidence)
        s_lo, s_hi = wilson_interval(s, n, confidence)
        rows.append({
            **dict(zip(keys, key)),
            "trials": n, "violations": v, "successes": s, "timeouts": t,
            "violation_rate": v / n, "violation_low": v_lo, "violation_high": v_hi,
            "success_rate": s / n, "success_low": s_lo, "success_high": s_hi,
            "safe_fraction": float(cell.safe_fraction.mean()),
        })
    return pd.DataFrame(rows)
