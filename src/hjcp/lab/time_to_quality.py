"""Wall time until a learner's member first reaches a quality on its alpha curve (``hjcp bench time-to-quality``).

Both learners are validated by the same ``quality.CurveValidation`` on the
same held-out trials, every ``eval_every`` updates. The training clock leaves
the validator's own time out, so a learner is not charged for being measured.
hjcp's learner runs first, within its update budget; Stable-Baselines3's
(``hjcp.lab.sb3_race.HJDDPG``) then runs until it reaches the target or until
``cap_factor`` times hjcp's time.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import pandas as pd

from hjcp.learn.config import DDPGConfig
from hjcp.learn.ddpg import train
from hjcp.evaluate.quality import CurveValidation
from hjcp.core.protocols import Env


class _Reached(Exception):
    """Raised by the stopwatch inside ``ddpg.train`` once the target is met: the race is over for hjcp."""


class Stopwatch:
    """A validator wrapper: logs each validation against the training clock, which excludes validating."""

    def __init__(self, validate: CurveValidation, target: float):
        self.validate, self.target = validate, float(target)
        self.columns = validate.columns
        self.start = time.perf_counter()
        self.validating_s = 0.0
        self.rows: list[dict] = []

    def training_s(self) -> float:
        return time.perf_counter() - self.start - self.validating_s

    def check(self, member, updates: int) -> bool:
        """Validate at ``updates``; True once the quality reaches the target."""
        clock = self.training_s()
        began = time.perf_counter()
        metrics = self.validate(member)
        self.validating_s += time.perf_counter() - began
        self.rows.append({"updates": int(updates), "train_s": clock, **metrics})
        return metrics["val_quality"] >= self.target

    def reached(self) -> dict | None:
        """The first validation at the target, if any."""
        return next((r for r in self.rows if r["val_quality"] >= self.target), None)


@dataclass(frozen=True)
class Run:
    learner: str
    history: pd.DataFrame  # one row per validation: updates, train_s, val_quality, val_alpha, val_violation
    first: dict | None  # the first validation at the target, or None
    train_s: float  # training clock at the end of the run
    validating_s: float
    updates: int

    def line(self, target: float) -> str:
        if self.first is None:
            return (f"{self.learner}: not reached ({self.updates} updates, {self.train_s:.0f} s of training, "
                    f"best quality {self.history.val_quality.max():.3f})")
        return (f"{self.learner}: quality {self.first['val_quality']:.3f} >= {target:g} after "
                f"{self.first['updates']} updates, {self.first['train_s']:.1f} s of training")


def run_hjcp(env: Env, cfg: DDPGConfig, seed: int, validator: CurveValidation, target: float) -> Run:
    """hjcp's learner until the first validation at ``target`` or the end of its budget."""
    # Validate every eval_every updates from the start; the race's own target ends the run, not the recipe's rule.
    cfg = dataclasses.replace(cfg, select_after=0.0, stop_quality=None)
    watch = Stopwatch(validator, target)
    calls = []

    class Validate:  # ddpg.train's validator protocol; it validates every eval_every updates and at the last
        columns = watch.columns

        def __call__(self, member):
            calls.append(None)
            updates = min(len(calls) * cfg.eval_every, cfg.total_updates)
            if watch.check(member, updates):
                raise _Reached
            return {k: watch.rows[-1][k] for k in self.columns}

    try:
        train(cfg, seed, env=env, log=lambda line: None, validate=Validate(), rank=lambda metrics, update: (update,))
    except _Reached:
        pass
    return Run("hjcp", pd.DataFrame(watch.rows), watch.reached(), watch.training_s(), watch.validating_s,
               watch.rows[-1]["updates"])


def run_sb3(env: Env, cfg: DDPGConfig, seed: int, validator: CurveValidation, target: float,
            cap_s: float) -> Run:
    """SB3's DDPG on the HJ backup until the first validation at ``target`` or ``cap_s`` of training."""
    from stable_baselines3.common.callbacks import BaseCallback

    from hjcp.systems.highway.gym import HighwayEnv
    from hjcp.lab.sb3_race import make_sb3

    if env.name != "highway":
        raise ValueError(f"time-to-quality's SB3 side has a gymnasium view of the highway only, not {env.name}")
    watch = Stopwatch(validator, target)
    model = make_sb3(HighwayEnv(hard_reset_fraction=cfg.hard_reset_fraction, **env.options()), env, cfg, seed)

    class Validate(BaseCallback):
        def _on_step(self) -> bool:
            n = model._n_updates
            if n and n % cfg.eval_every == 0 and (not watch.rows or watch.rows[-1]["updates"] != n):
                if watch.check(model.member(), n):
                    return False
            return watch.training_s() < cap_s

    # A budget of updates far beyond the cap: the cap or the target ends the run.
    model.learn(total_timesteps=model.learning_starts + 100 * cfg.total_updates, callback=Validate())
    return Run("sb3", pd.DataFrame(watch.rows), watch.reached(), watch.training_s(), watch.validating_s,
               model._n_updates)


def race(env: Env, cfg: DDPGConfig, seed: int, *, target: float = 0.95, cap_factor: float = 10.0,
         validator_options: dict | None = None, against_sb3: bool = True) -> tuple[Run, Run | None]:
    """hjcp, then SB3 capped at ``cap_factor`` times hjcp's time to ``target`` (or its whole run, if not reached);
    with ``against_sb3`` False, hjcp alone (and None for SB3)."""
    from hjcp.lab.sb3_race import check_supported

    if against_sb3:
        check_supported(cfg)  # before hjcp's run, not after it
    validator = CurveValidation(env, seed, **(validator_options or {}))  # the same held-out trials for both
    ours = run_hjcp(env, cfg, seed, validator, target)
    if not against_sb3:
        return ours, None
    reference_s = ours.first["train_s"] if ours.first else ours.train_s
    theirs = run_sb3(env, cfg, seed, validator, target, cap_factor * reference_s)
    return ours, theirs
