"""Evaluation cells (alpha x controller) and their interval summaries; Phase 2 runs are in ``hjcp.certification``.

Controllers are named by the grammar of ``hjcp.names`` (re-exported here), so
that a file name says what ran.
"""

from __future__ import annotations

import os
from collections.abc import Mapping

import numpy as np
import pandas as pd

from hjcp.conformal import wilson_interval
from hjcp.ensemble_calibration import PAPER_MODE
from hjcp.io import read_ensemble_quantiles, read_quantile
from hjcp.names import (CONTROLLER_PATTERN, ControllerSpec, alpha_label, configuration,  # noqa: F401
                        configuration_label, parse_controller, parse_subset, subset_label)

# Summaries need no torch (the Snakefile imports this module); the functions that build and run controllers
# import it when called.


# -- controllers and cells ---------------------------------------------------------------------

def build_controller(spec: ControllerSpec, members: Mapping[int, object], quantiles: Mapping[int, float], env):
    """The controller ``spec`` names: pi_nom, Algorithm 1 on one member, or Algorithm 2 on several."""
    from hjcp.filters import EnsembleFilter, SwitchingFilter
    from hjcp.strategies import STRATEGIES
    from hjcp.nominal import NominalController

    if spec.kind == "nominal":
        return NominalController(env)
    missing = [s for s in spec.members if s not in members or s not in quantiles]
    if missing:
        raise ValueError(f"{spec.name}: no member or quantile for seeds {missing}")
    if spec.kind == "member":
        (seed,) = spec.members
        return SwitchingFilter(members[seed], quantiles[seed], env=env)
    if spec.strategy not in STRATEGIES:
        raise ValueError(f"{spec.name}: unknown strategy {spec.strategy!r}")
    return EnsembleFilter([members[s] for s in spec.members], [quantiles[s] for s in spec.members],
                          spec.strategy, env=env)


def initial_states(env, trials: int, stream_name: str, *keys: int, device: str = "cpu"):
    """The trial initial states of a stream; every controller of a comparison gets the same ones."""
    from hjcp.seeding import stream

    return env.sample_initial(int(trials), generator=stream(stream_name, *keys, device=device))


def load_controller(spec, member_paths, quantile_paths, env_options, device, alpha=None):
    """``quantile_paths``: seed -> its member's quantile file, or, for an ensemble in a mode other than the
    paper's, the one file of that ensemble and mode at ``alpha`` (``hjcp.ensemble_calibration.quantile_record``)."""
    env, members = _load_members(member_paths, env_options, device)
    return env, build_controller(spec, members, _read_quantiles(spec, quantile_paths, alpha), env)


def _load_members(member_paths, env_options, device):
    from hjcp.member import load_member
    from hjcp.systems import make_env

    return make_env(env_options), {int(s): load_member(p, device) for s, p in member_paths.items()}


def _read_quantiles(spec, quantile_paths, alpha):
    if spec.mode == PAPER_MODE:
        return {int(s): read_quantile(p, alpha) for s, p in quantile_paths.items()}
    return read_ensemble_quantiles(quantile_paths, alpha, spec.members, spec.mode)


def run_named(spec: ControllerSpec, simulate, *args, **kwargs):
    """``simulate(*args, **kwargs)``, with the controller's workflow name in a non-finite-state error."""
    from hjcp.rollout import NonFiniteStateError

    try:
        return simulate(*args, **kwargs)
    except NonFiniteStateError as exc:
        raise NonFiniteStateError(f"controller {spec.name}: {exc}") from None


def run_cell(
    controller_name: str,
    member_paths: Mapping[int, str | os.PathLike],
    quantile_paths: Mapping[int, str | os.PathLike],
    *,
    trials: int,
    seed: int,
    alpha: float | None,
    env_options: dict | None = None,
    device: str = "cpu",
    stream_name: str = "evaluation",
) -> pd.DataFrame:
    """Per-trial outcomes of one cell, on the initial states of ``stream_name`` (``"evaluation"``, or
    ``"selection"`` for the disjoint trials on which Table 2 chooses its best member)."""
    (frame,) = run_cells(controller_name, member_paths, {alpha: quantile_paths}, trials=trials, seed=seed,
                         env_options=env_options, device=device, stream_name=stream_name)
    return frame


def run_cells(
    controller_name: str,
    member_paths: Mapping[int, str | os.PathLike],
    quantile_paths_by_alpha: Mapping[float | None, object],
    *,
    trials: int,
    seed: int,
    env_options: dict | None = None,
    device: str = "cpu",
    stream_name: str = "evaluation",
    deployed: bool = False,
) -> list:
    """One controller's cells at several alphas (``alpha -> quantile_paths`` as ``run_cell`` takes them), in
    that order: the members are loaded once and every alpha runs on the same trials, so each frame is the
    one ``run_cell`` gives for its alpha, byte for byte. This is the workflow's evaluate job: one process per
    controller rather than per cell spares a torch start-up (about 2 s) per cell.

    With ``deployed=True`` each item is ``(frame, states)`` instead, ``states`` being the cell's coverage (b)
    states (``hjcp.coverage.pick_deployment_states``, one fresh pick stream per cell) as a frame; recording
    the rollout changes none of its outcomes."""
    from hjcp.coverage import PICK_STREAM, pick_deployment_states
    from hjcp.rollout import simulate
    from hjcp.seeding import stream

    spec = parse_controller(controller_name)
    if deployed and spec.kind == "nominal":
        raise ValueError("pi_nom alone releases no bound: it has no coverage (b) states")
    env, members = _load_members(member_paths, env_options, device)
    x0 = initial_states(env, trials, stream_name, seed, device=device)
    items = []
    for alpha, quantile_paths in quantile_paths_by_alpha.items():
        controller = build_controller(spec, members, _read_quantiles(spec, quantile_paths, alpha), env)
        out = run_named(spec, simulate, env, controller, x0, record=deployed)
        frame = outcome_frame(spec, out, alpha)
        if deployed:
            states = pick_deployment_states(controller, out, stream(PICK_STREAM, seed, device=device))
            items.append((frame, states.to_frame(spec.members)))
        else:
            items.append(frame)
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
