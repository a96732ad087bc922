"""Train one member and write its checkpoint and CSV training log (what ``hjcp train`` runs)."""

from __future__ import annotations

import dataclasses
import os
import sys
from pathlib import Path

import torch

from hjcp import __version__
from hjcp.config import resolve_device
from hjcp.ddpg import DDPGConfig, train
from hjcp.env import Highway
from hjcp.io import atomic_write
from hjcp.member import save_member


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
    log=None,
) -> dict:
    """Train the member ``seed`` and write ``out`` (the checkpoint) and ``csv`` (the training log).

    Returns the timing: ``{"wall_s", "updates_per_s", "selected_update"}``;
    timings go to the log, not into the checkpoint, so that the same seed and
    config give the same bytes.
    """
    cfg = train_config if isinstance(train_config, DDPGConfig) else DDPGConfig.from_dict(dict(train_config))
    cfg = dataclasses.replace(cfg, device=resolve_device(cfg.device))
    env = Highway(**(env_options or {}))
    log = log or (lambda line: print(line, file=sys.stderr, flush=True))
    result = train(cfg, seed, env=env, log=log)
    save_member(out, result.member, extra={"versions": {"hjcp": __version__, "torch": str(torch.__version__)}})
    csv = default_log_path(out) if csv is None else Path(csv)
    atomic_write(csv, lambda tmp: result.history.to_csv(tmp, index=False, float_format="%.6g"))
    log(f"trained member {seed}: {result.wall_s:.1f} s, {result.updates_per_s:.1f} updates/s, "
        f"selected update {result.selected_update}")
    return {"wall_s": result.wall_s, "updates_per_s": result.updates_per_s,
            "selected_update": result.selected_update}
