"""Train one member and write its checkpoint and CSV training log (what ``hjcp train`` runs)."""

from __future__ import annotations

import dataclasses
import os
import sys
from pathlib import Path

import torch

from hjcp import __version__
from hjcp.core.device import resolve_device
from hjcp.learn.config import DDPGConfig
from hjcp.learn.ddpg import TrainResult, best_success, train
from hjcp.core.protocols import Env
from hjcp.systems import make_env
from hjcp.core.files import atomic_write
from hjcp.core.progress import on_terminal
from hjcp.learn.member import save_member
from hjcp.core.seeding import stream


class ConformalValidation:
    """The workflow's validate step: Algorithm 1 on held-out trials, at the member's own calibrated q_hat.

    With ``eval_alpha`` set, the current networks are calibrated on
    ``eval_calibration`` held-out trajectories (their own streams) and run at
    q_hat(eval_alpha), the deployed metric; otherwise at ``q = eval_threshold``.
    Its streams are disjoint from the calibration and evaluation streams.
    """

    columns = ("val_q", "val_violation", "val_success")
    quality_column = "val_success"

    def __init__(self, env: Env, cfg: DDPGConfig, seed: int):
        device = torch.device(cfg.device)
        self.env, self.cfg, self.seed = env, cfg, int(seed)
        self.x0 = env.sample_initial(cfg.eval_trials, generator=stream("validation", seed, device=device))

    def __call__(self, member) -> dict[str, float]:
        from hjcp.safety.calibration import calibrate
        from hjcp.core.conformal import conformal_quantile
        from hjcp.safety.filters import SwitchingFilter
        from hjcp.core.rollout import simulate

        cfg, env, device = self.cfg, self.env, self.x0.device
        q = cfg.eval_threshold
        if cfg.eval_alpha is not None:
            table = calibrate(env, member, cfg.eval_calibration,
                              initial_generator=stream("validation-calibration", self.seed, device=device),
                              pick_generator=stream("validation-pick", self.seed, device=device))
            q = conformal_quantile(table.score.to_numpy(), cfg.eval_alpha)
        out = simulate(env, SwitchingFilter(member, q, env=env), self.x0)
        return {"val_q": q, "val_violation": out.violated.float().mean().item(),
                "val_success": out.success.float().mean().item()}


def best_quality(metrics: dict[str, float], update: int) -> tuple:
    """The curve ranking: highest quality on the alpha curve, then lower violation there, then later."""
    return (metrics["val_quality"], -metrics["val_violation"], update)


def _success(env: Env, cfg: DDPGConfig, seed: int, *, alphas, max_violation):
    return ConformalValidation(env, cfg, seed), best_success  # at eval_alpha alone: no curve to judge


def _curve(env: Env, cfg: DDPGConfig, seed: int, *, alphas, max_violation):
    from hjcp.evaluate.quality import CurveValidation

    validate = CurveValidation(env, seed, n_cal=cfg.eval_calibration, trials=cfg.eval_trials, alphas=alphas,
                               max_violation=max_violation, device=cfg.device)
    return validate, best_quality


# ``validation.rule`` (``DDPGConfig.select_by``): a validate step and its checkpoint ranking. A new rule is one entry here
# (and the enum of the schema's ``train.validation.rule``).
SELECTORS = {"success": _success, "curve": _curve}


def fit(cfg: DDPGConfig, seed: int, env: Env, log=print, *, alphas=None, max_violation=None,
        on_row=None, bar: bool = False) -> TrainResult:
    """``ddpg.train`` with the workflow's checkpoint choice: ``SELECTORS[cfg.select_by]``, judging the alpha
    curve at ``alphas`` and ``max_violation`` (``hjcp.pipeline.config.checkpoint_selection``; the defaults are
    ``hjcp.evaluate.quality``'s). The recipe's ``eval_alphas``, when set, takes the place of ``alphas``."""
    from hjcp.evaluate.quality import CURVE_ALPHAS, MAX_VIOLATION

    if cfg.eval_alphas is not None:
        alphas = cfg.eval_alphas
    validate, rank = SELECTORS[cfg.select_by](
        env, cfg, seed, alphas=tuple(CURVE_ALPHAS if alphas is None else alphas),
        max_violation=MAX_VIOLATION if max_violation is None else max_violation)
    return train(cfg, seed, env=env, log=log, validate=validate, rank=rank, on_row=on_row, bar=bar)


LOG_FLOAT_FORMAT = "%.6g"


def partial_log_path(csv: str | os.PathLike) -> Path:
    """``seed1.train.csv`` -> ``seed1.train.csv.partial``: the training log as it grows, row by row, until the
    finished log takes its place (``tail -f`` it to watch a training run)."""
    csv = Path(csv)
    return csv.with_name(csv.name + ".partial")


def _append_row(path: Path, row: dict) -> None:
    import pandas as pd

    with open(path, "a") as handle:
        pd.DataFrame([row]).to_csv(handle, header=handle.tell() == 0, index=False, float_format=LOG_FLOAT_FORMAT)


def default_log_path(out: str | os.PathLike) -> Path:
    """``seed1.pt`` -> ``seed1.train.csv``."""
    out = Path(out)
    return out.with_name(out.name.removesuffix(".pt") + ".train.csv")


def train_member(
    seed: int,
    train_config: dict | DDPGConfig,
    out: str | os.PathLike,
    *,
    csv: str | os.PathLike | None = None,
    env_options: dict | None = None,
    selection: dict | None = None,
    log=None,
) -> dict:
    """Train the member ``seed`` and write ``out`` (the checkpoint) and ``csv`` (the training log);
    ``selection`` is the config's ``checkpoint_selection`` (the alpha curve that the curve rule judges).

    Returns the timing: ``{"wall_s", "updates_per_s", "selected_update"}``;
    timings go to the log, not into the checkpoint, so that the same seed and
    config give the same bytes.
    """
    cfg = train_config if isinstance(train_config, DDPGConfig) else DDPGConfig.from_dict(dict(train_config))
    cfg = dataclasses.replace(cfg, device=resolve_device(cfg.device))
    env = make_env(env_options)
    log = log or (lambda line: print(line, file=sys.stderr, flush=True))
    csv = default_log_path(out) if csv is None else Path(csv)
    growing = partial_log_path(csv)
    growing.unlink(missing_ok=True)
    result = fit(cfg, seed, env=env, log=log, on_row=lambda row: _append_row(growing, row), bar=on_terminal(),
                 **(selection or {}))
    save_member(out, result.member, extra={"versions": {"hjcp": __version__, "torch": str(torch.__version__)}})
    # The finished log replaces the growing one whole, so that csv is never seen half-written.
    atomic_write(csv, lambda tmp: result.history.to_csv(tmp, index=False, float_format=LOG_FLOAT_FORMAT))
    growing.unlink(missing_ok=True)
    log(f"trained member {seed}: {result.wall_s:.1f} s, {result.updates_per_s:.1f} updates/s, "
        f"selected update {result.selected_update}, stopped at {result.stop['stopped_update']} "
        f"({result.stop['reason']})")
    return {"wall_s": result.wall_s, "updates_per_s": result.updates_per_s,
            "selected_update": result.selected_update, "stop": result.stop}
