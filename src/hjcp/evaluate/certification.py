"""Phase 2 (Theorem 1): certification runs of a named policy on fresh trials, one certificate per N_cert."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence

import pandas as pd

from hjcp.core.conformal import certify
from hjcp.evaluate.cells import run_named
from hjcp.evaluate.controllers import load_controller
from hjcp.evaluate.names import parse_controller
from hjcp.evaluate.trials import TrialSet


def run_certification(
    controller_name: str,
    member_paths: Mapping[int, str | os.PathLike],
    quantile_paths: Mapping[int, str | os.PathLike],
    *,
    alpha: float,
    n_cert: Sequence[int],
    delta: float,
    seed: int,
    env_options: dict | None = None,
    device: str = "cpu",
) -> pd.DataFrame:
    """Theorem 1 for one policy: for each N_cert, N_cert fresh trials (their own stream) and the certificate."""
    from hjcp.core.rollout import simulate

    spec = parse_controller(controller_name)
    env, controller = load_controller(spec, member_paths, quantile_paths, env_options, device, alpha)
    rows = []
    for n in n_cert:
        x0 = TrialSet.certification(seed, n).initial_states(env, device)
        out = run_named(spec, simulate, env, controller, x0)
        k = int((out.margin_min <= 0).sum())  # J <= 0: some visited state in the failure set
        c = certify(int(n), k, delta)
        rows.append({"policy": spec.name, "alpha": float(alpha), "n_cert": c.n, "k": c.k, "beta_a": c.a,
                     "beta_b": c.b, "mean": c.mean, "delta": c.delta, "lower_bound": c.lower,
                     "empirical_safe_rate": (c.n - c.k) / c.n})
    return pd.DataFrame(rows)
