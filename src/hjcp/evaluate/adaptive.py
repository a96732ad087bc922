"""The adaptive mode run as a sequence of trials, beside the fixed modes on the same trials, at the training
distribution and under shifts that no mode was calibrated for.

One sequence per distribution (``shift``): ``trials`` initial states from one stream, shared by every controller
and mode (common random numbers, so that differences are paired trial by trial). For each member (Algorithm 1)
and for the full ensemble (Algorithm 2, ``multiple``):

* ``adaptive`` runs the trials in batches (``hjcp.safety.adaptive``), its threshold moving between batches;
* the fixed modes run the same trials at their stored thresholds: the paper's (``per_member``), the tested
  closed-loop threshold (``closed_loop_tested``) and, for the ensemble, the joint mode, which is where its
  adaptive twin starts (for a member the start is the paper's quantile itself).

Every trial records its outcome and, if pi_nom acted in it, one release state drawn uniformly among its nominal
steps, its score (``score``, against the threshold ``q``; for the ensemble in the paper's mode, whose members keep
their own thresholds, ``max_j (r_j - q_j)`` against 0) and whether the deployed bound failed there
(``error``; pi_safe rolled out from it gives ``V*``): the coverage at the filter's own release states.

A shift is a mapping with ``env``, options of the system that replace the config's (``oncoming: lateral``), and
``initial``, where trials start: ``paper`` (the system's initial law) or ``hard_reset`` (the system's hardest
encounter, a narrower box inside the paper's that a quarter of training resets from).
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Callable, Mapping, Sequence

import numpy as np
import pandas as pd

from hjcp.safety.adaptive import AdaptiveSettings, track
from hjcp.safety.modes import PAPER_MODE

DEFAULT_SHIFT = "none"  # the training distribution: the config's system, trials from its initial law
INITIAL_LAWS = ("paper", "hard_reset")
COLUMNS = ("shift", "controller", "mode", "trial", "batch", "q", "eta", "violated", "success", "timed_out",
           "released", "score", "error")


def shift_env(env_options: Mapping, shift: Mapping | None):
    """The system and its initial-state sampler ``sample(n, generator)`` under ``shift`` (None: the config's)."""
    from hjcp.systems import check_options, make_env

    shift = dict(shift or {})
    options = {**dict(env_options), **dict(shift.get("env", {}))}
    check_options(options)
    env = make_env(options)
    initial = shift.get("initial", "paper")
    if initial not in INITIAL_LAWS:
        raise ValueError(f"adaptive shift initial: {initial!r} is not one of {list(INITIAL_LAWS)}")
    if initial == "paper":
        return env, lambda n, generator: env.sample_initial(n, generator=generator)
    if not hasattr(env, "hard_reset"):
        raise ValueError(f"adaptive shift initial: hard_reset, but system {env.name!r} has no hard_reset box")
    return env, lambda n, generator: env.hard_reset(n, generator=generator)


def residual_matrix(env, members: Sequence, x, horizon: int | None = None):
    """``(n, M)`` residuals ``V_j(x) - V*_j(x)``, V* from each member's own pi_safe."""
    import torch

    from hjcp.safety.calibration import residuals_at

    if x.shape[0] == 0:
        return torch.zeros((0, len(members)), dtype=torch.float64)
    return residuals_at(env, members, x, horizon).double()


def _score_scaled(scales: Sequence[float]) -> Callable:
    """The score against a multiplier q of the scales: ``max(0, max_j r_j / sigma_j)``; the bound fails iff > q."""
    s = np.asarray(scales, dtype=np.float64)
    return lambda r: np.maximum(0.0, (r / s).max(axis=1)) if r.shape[0] else np.zeros(0)


def _score_each(quantiles: Sequence[float]) -> Callable:
    """The score against fixed per-member thresholds q_j: ``max_j (r_j - q_j)``; some bound fails iff > 0."""
    q = np.asarray(quantiles, dtype=np.float64)
    return lambda r: (r - q).max(axis=1) if r.shape[0] else np.zeros(0)


def run_sequence(env, make_filter: Callable[[float], object], members: Sequence, score: Callable, x0, *,
                 q1: float, eta: float, alpha: float, batch: int, pick, horizon: int | None = None):
    """Runs the trials ``x0`` in batches of ``batch`` with ``make_filter(q)`` at the tracked threshold (fixed at
    ``q1`` when ``eta`` is 0), scoring one release state per trial (``score(residuals)``, compared with q).

    Returns the tracked sequence (``hjcp.safety.adaptive.Tracked``) and one row per trial."""
    import torch

    from hjcp.core.rollout import simulate
    from hjcp.safety.closed_loop import pick_release_steps

    n = x0.shape[0]
    if n % batch:
        raise ValueError(f"{n} trials are not a whole number of batches of {batch}")
    rows = []

    def observe(k, q):
        xb = x0[k * batch:(k + 1) * batch]
        if math.isinf(q):  # every bound is -inf: pi_nom is never released, and nothing is scored
            out = simulate(env, make_filter(q), xb, record=False)
            trials, states = torch.zeros(0, dtype=torch.long), xb[:0]
        else:
            out = simulate(env, make_filter(q), xb, record=True)
            trials, steps = pick_release_steps(out.sources, pick)
            states = out.states[steps + 1, trials]
        scores = score(residual_matrix(env, members, states, horizon).cpu().numpy())
        error, scored = np.full(batch, np.nan), np.full(batch, np.nan)
        error[trials.cpu().numpy()] = (scores > q).astype(float)
        scored[trials.cpu().numpy()] = scores
        rows.append(pd.DataFrame({"trial": np.arange(k * batch, (k + 1) * batch), "batch": k, "q": q, "eta": eta,
                                  "violated": out.violated.cpu().numpy(), "success": out.success.cpu().numpy(),
                                  "timed_out": out.timed_out.cpu().numpy(), "released": ~np.isnan(error),
                                  "score": scored, "error": error}))
        return scores

    with torch.inference_mode():
        tracked = track(observe, n // batch, q1, eta, alpha)
    return tracked, pd.concat(rows, ignore_index=True)


def name_key(name: str) -> int:
    """A name (a shift's, a mode's) as a stream key: its streams stay its own whatever else the config or the
    registry lists, and in whatever order."""
    return zlib.crc32(name.encode())


def adaptive_sequences(env, sample, members: Mapping[int, object], paper: Mapping[int, float],
                       scales: Mapping[int, float], tested: Mapping[str, float], joint, alpha: float,
                       settings: AdaptiveSettings,
                       *, shift: str, seed: int = 0, device="cpu", horizon: int | None = None) -> pd.DataFrame:
    """Every member and the full ensemble, each in ``adaptive`` and in the fixed modes, on one sequence of
    trials: one row per controller, mode and trial (``COLUMNS``).

    ``paper``: seed -> the paper's quantile at ``alpha``; ``scales``: seed -> the scale of the member's scores
    (the standard deviation of its calibration residuals ``V - V*``), which its step is a share of; ``tested``:
    owner (``member3``, ``ensemble``) -> its ``closed_loop_tested`` threshold (a member's q, the ensemble's
    multiplier of the scales; an owner left out is not run in that mode); ``joint``: the full ensemble's
    ``JointCalibration`` (its scales, and its multiplier's open-loop quantile, where its adaptive filter starts).
    The ``q`` column is the threshold (a member's) or the multiplier (the ensemble's) in force; NaN for the
    ensemble in the paper's mode, whose thresholds are its members' own."""
    from hjcp.core.conformal import conformal_quantile
    from hjcp.core.seeding import stream
    from hjcp.evaluate.names import ensemble_name, member_name
    from hjcp.safety.filters import EnsembleFilter, SwitchingFilter
    from hjcp.safety.modes import MODES

    key = name_key(shift)
    x0 = sample(settings.trials, stream("adaptive-trials", int(seed), key, device=device))
    seeds = sorted(int(s) for s in members)
    frames = []

    def run(controller, owner_key, mode, make, ordered, score, q1, eta, batch):
        # keys: the sequence, the owner (0 and its seed for a member, 1 and its seeds as bits for an ensemble)
        # and the mode
        if mode not in MODES:
            raise ValueError(f"unknown calibration mode {mode!r}")
        pick = stream("adaptive-pick", int(seed), key, *owner_key, name_key(mode), device=device)
        _, rows = run_sequence(env, make, ordered, score, x0, q1=q1, eta=eta, alpha=alpha, batch=batch,
                               pick=pick, horizon=horizon)
        frames.append(rows.assign(shift=shift, controller=controller, mode=mode))

    whole = settings.trials  # a fixed mode's threshold never moves: one batch of every trial
    for s in seeds:
        member = members[s]
        make = lambda q, member=member: SwitchingFilter(member, q, env=env)  # noqa: E731
        score = _score_scaled([1.0])
        q0 = float(paper[s])
        run(member_name(s), (0, s), PAPER_MODE, make, [member], score, q0, 0.0, whole)
        if member_name(s) in tested:
            run(member_name(s), (0, s), "closed_loop_tested", make, [member], score,
                float(tested[member_name(s)]), 0.0, whole)
        if math.isfinite(q0):
            run(member_name(s), (0, s), "adaptive", make, [member], score, q0, settings.step * float(scales[s]),
                settings.batch)
    if len(seeds) > 1:
        ordered = [members[s] for s in seeds]
        owner_key = (1, sum(1 << s for s in seeds))
        name = ensemble_name(seeds, "multiple")
        sigma = [float(v) for v in joint.sigma]
        scaled = lambda q: EnsembleFilter(ordered, [c * q for c in sigma], "multiple", env=env)  # noqa: E731
        each = [float(paper[s]) for s in seeds]
        run(name, owner_key, PAPER_MODE, lambda q: EnsembleFilter(ordered, each, "multiple", env=env), ordered,
            _score_each(each), 0.0, 0.0, whole)
        frames[-1]["q"] = np.nan
        q0 = float(conformal_quantile(joint.scores, alpha))
        run(name, owner_key, "joint", scaled, ordered, _score_scaled(sigma), q0, 0.0, whole)
        if "ensemble" in tested:
            run(name, owner_key, "closed_loop_tested", scaled, ordered, _score_scaled(sigma), float(tested["ensemble"]),
                0.0, whole)
        if math.isfinite(q0):  # the multiplier is in units of the scales already
            run(name, owner_key, "adaptive", scaled, ordered, _score_scaled(sigma), q0, settings.step, settings.batch)
    table = pd.concat(frames, ignore_index=True)
    return table[list(COLUMNS)]
