"""How an ensemble's members get their quantiles: one registry entry per calibration mode.

In Algorithm 2, pi_nom acts when *any* member's bound ``V_j(x_next) - q_j`` is
positive, so the step is covered only if the releasing member's bound holds.
Calibrated one by one at alpha (the paper's mode), each bound holds with
probability >= 1 - alpha, and all of them together only with >= 1 - M alpha.

* ``per_member``: the paper; member j at alpha on its own calibration set.
* ``bonferroni``: member j at alpha / M on the ensemble's own q = 0 switching
  states (the joint mode's calibration split, every state of it): all M bounds
  hold together with probability >= 1 - alpha there (a union bound, which needs
  the M bounds to be calibrated on one distribution; each member's own set
  would give M distributions and no joint statement).
* ``joint``: one set of states from the ensemble's own q = 0 switching
  rollouts; each member's residual ``r_j = V_j - V*_j`` (V* from its own
  pi_safe); scales ``sigma_j`` fixed on a first split; on the second, one score
  per state ``s = max(0, max_j r_j / sigma_j)`` and one quantile q_hat at alpha.
  Every bound ``V_j - sigma_j q_hat`` then holds simultaneously with
  probability >= 1 - alpha for a state drawn like the calibration states.
* ``closed_loop`` and ``closed_loop_tested``: calibrated on the states at which
  the deployed filter itself releases pi_nom (``hjcp.safety.closed_loop``): a
  monotone fixed point, and a fixed sequence of exact tests whose threshold
  holds on its own release law with probability >= 1 - delta; for one member
  (Algorithm 1) and for the ensemble, whose multiplier scales the joint mode's
  sigma_j. Their quantiles come from rollouts, so a job of their own computes
  them (``closed_loop_record``) and the others read them.
* ``adaptive``: no fixed quantile; the threshold moves while the filter runs, from the errors of the bound it
  observes at its release states (``hjcp.safety.adaptive``), for one member and for the ensemble (a multiplier
  of the joint mode's sigma_j). It runs as a sequence of trials of its own (``hjcp.evaluate.adaptive``, the
  workflow's ``adaptive`` target), not in the evaluation cells.

Every fixed mode ends in one quantile per member, so Algorithm 2 runs unchanged.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

from typing import TYPE_CHECKING

import numpy as np

from hjcp.core.conformal import conformal_quantile

if TYPE_CHECKING:
    import torch

# Importing this module needs no torch, so that the workflow can list the modes when it parses.


@dataclass(frozen=True)
class JointCalibration:
    """The joint mode's scales (one per member) and its scores, one per state of the scoring split."""

    sigma: np.ndarray
    scores: np.ndarray
    residuals: np.ndarray | None = None  # (n, M) V_j - V*_j at every state of the calibration split

    def bonferroni(self, alpha: float) -> list[float]:
        """Each member at alpha / M on the calibration split's states: ``max(0, r_j)``'s conformal quantile."""
        if self.residuals is None:
            raise ValueError("this JointCalibration keeps no residuals; build it with joint_calibration")
        m = self.residuals.shape[1]
        return [float(conformal_quantile(np.maximum(0.0, self.residuals[:, j]), alpha / m)) for j in range(m)]

    def quantiles(self, alpha: float) -> list[float]:
        q = conformal_quantile(self.scores, alpha)
        return [float(s * q) for s in self.sigma]


def residuals(env, members: Sequence, n: int, *, initial_generator: torch.Generator,
              pick_generator: torch.Generator, horizon: int | None = None) -> torch.Tensor:
    """``(n, M)`` residuals ``V_j(x) - V*_j(x)`` at one visited state of each of ``n`` trajectories of the
    ensemble's training-time switching rule (Algorithm 2 with every q = 0, multiple)."""
    import torch

    from hjcp.safety.calibration import residuals_at, visited_states
    from hjcp.safety.filters import EnsembleFilter

    with torch.inference_mode():
        switching = EnsembleFilter(list(members), [0.0] * len(members), "multiple", env=env)
        x, _ = visited_states(env, switching, n, initial_generator=initial_generator, pick_generator=pick_generator)
        return residuals_at(env, members, x, horizon)


def residual_table(env, members: Sequence, seeds: Sequence[int], n_cal: int, n_fresh: int, device="cpu",
                   horizon: int | None = None):
    """An ensemble's residuals at its own q = 0 switching states, as a ``joint_residuals`` file holds them:
    ``n_cal`` rows of split ``calibration`` (the joint mode's) and ``n_fresh`` of split ``fresh`` (coverage (a)),
    each from streams of its own; one column ``r<seed>`` per member."""
    import pandas as pd

    from hjcp.core.seeding import stream

    frames = []
    for split, n, key in (("calibration", n_cal, "joint"), ("fresh", n_fresh, "coverage-joint")):
        r = residuals(env, members, n, initial_generator=stream(f"{key}-calibration", 0, device=device),
                      pick_generator=stream(f"{key}-pick", 0, device=device), horizon=horizon).double().cpu().numpy()
        frames.append(pd.DataFrame({"split": split, **{f"r{s}": r[:, j] for j, s in enumerate(seeds)}}))
    return pd.concat(frames, ignore_index=True)


def joint_calibration(r, scale_share: float = 0.5) -> JointCalibration:
    """Scales from the first ``scale_share`` of the rows of ``r`` (``(n, M)``, a tensor or an array; their
    standard deviation), scores from the rest."""
    n = r.shape[0]
    k = int(round(scale_share * n))
    if not 0 < k < n:
        raise ValueError(f"joint calibration needs states for both splits, got {n} states and share {scale_share}")
    r = r.double().cpu().numpy() if hasattr(r, "cpu") else np.asarray(r, dtype=np.float64)
    sigma = np.maximum(r[:k].std(axis=0), 1e-6)
    scores = np.maximum(0.0, (r[k:] / sigma).max(axis=1))
    return JointCalibration(sigma=sigma, scores=scores, residuals=r)


def _joint(scores: Sequence[np.ndarray], joint: JointCalibration | None, alpha: float) -> list[float]:
    if joint is None:
        raise ValueError("the joint mode needs a JointCalibration of the ensemble's own states")
    return joint.quantiles(alpha)


def _bonferroni(scores: Sequence[np.ndarray], joint: JointCalibration | None, alpha: float) -> list[float]:
    if joint is None:
        raise ValueError("the bonferroni mode needs a JointCalibration of the ensemble's own states")
    if joint.residuals.shape[1] != len(scores):
        raise ValueError(f"the joint calibration holds {joint.residuals.shape[1]} members, not {len(scores)}")
    return joint.bonferroni(alpha)


def _online(scores, joint, alpha):
    raise ValueError("the adaptive mode has no fixed quantile: its threshold moves while the filter runs "
                     "(hjcp.evaluate.adaptive.adaptive_sequences)")


def _from_rollouts(scores, joint, alpha):
    raise ValueError("closed-loop quantiles come from rollouts of the deployed filter "
                     "(hjcp.safety.closed_loop.closed_loop_calibration), not from scores; read its quantile file")


@dataclass(frozen=True)
class Mode:
    """One calibration mode: ``quantiles(per-member scores, joint or None, alpha)`` -> one quantile per member."""

    name: str
    description: str
    quantiles: Callable[[Sequence[np.ndarray], JointCalibration | None, float], list[float]]
    needs_joint: bool  # calibrated on the ensemble's own states (a JointCalibration), not the members' sets
    closed_loop: bool = False  # calibrated by rollouts of the deployed filter, in a job of its own
    for_members: bool = False  # also calibrates a single member (Algorithm 1), as ``member3_<mode>``
    online: bool = False  # no fixed quantile: the threshold moves as trials run, in a target of its own
    # How many exchangeable scores stand behind the quantiles (Lemma 1's n); the members' sets by default
    calibration_size: Callable[[Sequence[np.ndarray], JointCalibration | None], int] = \
        lambda scores, joint: len(scores[0])

    def __call__(self, scores: Sequence[np.ndarray], joint: JointCalibration | None, alpha: float) -> list[float]:
        return self.quantiles(scores, joint, alpha)


PAPER_MODE = "per_member"

# In this order in tables and figures. Everything that names a mode follows from here: the controller names
# (``ensemble1-5_multiple_joint``; the paper's mode has no suffix), the config check, the workflow's cells,
# Tables 1 and 2, Fig. 3a, the coverage audit and the risk stage. Adding a mode is one entry.
MODES: Mapping[str, Mode] = {m.name: m for m in (
    Mode(PAPER_MODE, "the paper: each member at alpha on its own calibration set",
         lambda scores, joint, alpha: [conformal_quantile(s, alpha) for s in scores], False),
    Mode("bonferroni", "each member at alpha / M on the ensemble's own switching states: all M bounds hold "
         "together w.p. >= 1 - alpha there", _bonferroni, True,
         calibration_size=lambda scores, joint: len(joint.residuals)),
    Mode("joint", "one max-of-scaled-residuals score on the ensemble's own switching states, one quantile",
         _joint, True, calibration_size=lambda scores, joint: len(joint.scores)),
    Mode("closed_loop", "a heuristic at deployment: calibrated on the states where the deployed filter releases "
         "pi_nom, by a monotone fixed point (Lemma 1 holds for the last iterate's release law, not for the "
         "deployed threshold's)", _from_rollouts, True, closed_loop=True,
         for_members=True),
    Mode("closed_loop_tested", "the largest of a fixed sequence of thresholds whose coverage on its own release "
         "states an exact test shows (w.p. >= 1 - delta)", _from_rollouts, True, closed_loop=True,
         for_members=True),
    Mode("adaptive", "online: the threshold moves between batches of trials by the bound's observed errors at "
         "release states; long-run miscoverage within (B - L + eta n_max) / (eta N) of alpha for any sequence",
         _online, True, for_members=True, online=True),
)}


def mode(name: str) -> Mode:
    if name not in MODES:
        raise ValueError(f"unknown calibration mode {name!r}; known modes: {list(MODES)}")
    return MODES[name]


def ordered(names) -> list[str]:
    """``names`` in the registry's order."""
    return [name for name in MODES if name in set(names)]


def suffix(name: str) -> str:
    """What a mode adds to an ensemble's controller name and table key: nothing for the paper's mode. An online
    mode has none: it names no controller of the evaluation cells."""
    if mode(name).online:
        raise ValueError(f"mode {name!r} has no fixed quantile, so no controller of the evaluation cells; its "
                         "sequences (hjcp.evaluate.adaptive) name their mode in a column")
    return "" if name == PAPER_MODE else f"_{name}"


def suffix_pattern() -> str:
    """The alternatives of the mode suffixes in a controller-name regex (the paper's mode has none; an online
    mode names no controller of the cells: its sequences name theirs by a column)."""
    return "|".join(name for name in fixed_modes() if name != PAPER_MODE)


def member_suffix_pattern() -> str:
    """The alternatives of the suffixes a single member's controller name may carry (``member3_closed_loop``)."""
    return "|".join(name for name in fixed_modes() if MODES[name].for_members and name != PAPER_MODE)


def fixed_modes(names=None) -> list[str]:
    """Of ``names`` (default: the registry), in the registry's order, the modes that fix one quantile per member
    before deployment: every mode but the online ones, and all that the evaluation cells run."""
    return [name for name in ordered(MODES if names is None else names) if not MODES[name].online]


def score_modes(names) -> list[str]:
    """Of ``names``, in the registry's order, the modes computed from scores alone (no rollouts of their own)."""
    return [name for name in fixed_modes(names) if not MODES[name].closed_loop]


def rollout_modes(names) -> list[str]:
    """Of ``names``, in the registry's order, the fixed modes calibrated by rollouts of the deployed filter."""
    return [name for name in fixed_modes(names) if MODES[name].closed_loop]


def member_modes(names) -> list[str]:
    """Of ``names``, the modes other than the paper's that also calibrate a single member."""
    return [name for name in fixed_modes(names) if MODES[name].for_members and name != PAPER_MODE]


def config_problems(config: dict) -> list[str]:
    """What in a validated config names a mode this registry lacks, one message per problem."""
    modes = config["evaluation"].get("modes", [PAPER_MODE])
    problems = [f"evaluation.modes: unknown calibration mode {name!r}; known modes: {list(MODES)}"
                for name in modes if name not in MODES]
    problems += [f"evaluation.modes: {name!r} has no fixed quantile to evaluate in cells; it runs in its own "
                 "target (snakemake -c2 adaptive, config section adaptive)" for name in modes
                 if name in MODES and MODES[name].online]
    if PAPER_MODE not in modes:
        problems.append(f"evaluation.modes must keep the paper's mode {PAPER_MODE!r}: Tables 1 and 2 set the "
                        "paper's numbers beside it")
    return problems


def quantile_record(name: str, seeds: Sequence[int], scores: Sequence[np.ndarray], joint: JointCalibration | None,
                    alpha: float) -> dict:
    """One ensemble's quantiles in mode ``name`` at ``alpha``, as its quantile file stores them: one q_hat per
    member (``"inf"`` where none is finite), read back by ``hjcp.artifacts.read_ensemble_quantiles``."""
    from hjcp.artifacts import q_hat_json

    m = mode(name)
    if m.closed_loop:
        raise ValueError(f"mode {name!r} is calibrated by rollouts: write its record with closed_loop_record")
    if len(scores) != len(seeds):
        raise ValueError(f"{len(seeds)} seeds but {len(scores)} score sets")
    qs = m(scores, joint, float(alpha))  # a mode that needs a JointCalibration refuses None itself
    record = {"mode": name, "alpha": float(alpha), "seeds": [int(s) for s in seeds],
              "q_hat": {str(int(s)): q_hat_json(q) for s, q in zip(seeds, qs)}}
    if m.needs_joint:
        record["joint"] = {"sigma": [float(x) for x in joint.sigma], "n_scores": int(len(joint.scores))}
    else:
        record["n_cal"] = [int(len(s)) for s in scores]
    return record


def closed_loop_record(name: str, seeds: Sequence[int], scales: Sequence[float], calibration, alpha: float) -> dict:
    """A closed-loop calibration (``hjcp.safety.closed_loop.ClosedLoopCalibration``) as its quantile file stores
    it: member j's quantile is ``scales[j] * q_hat``, the streams that led there, and ``calibration_states``,
    the exchangeable scores behind ``q_hat`` (Lemma 1's n; null for a tested threshold, which is fixed)."""
    from hjcp.artifacts import q_hat_json

    if not mode(name).closed_loop:
        raise ValueError(f"mode {name!r} is not calibrated by rollouts")
    if len(scales) != len(seeds):
        raise ValueError(f"{len(seeds)} seeds but {len(scales)} scales")
    return {"mode": name, "alpha": float(alpha), "seeds": [int(s) for s in seeds],
            "q_hat": {str(int(s)): q_hat_json(float(c) * calibration.q_hat) for s, c in zip(seeds, scales)},
            "closed_loop": {"multiplier": q_hat_json(calibration.q_hat), "scales": [float(c) for c in scales],
                            "converged": bool(calibration.converged),
                            "calibration_states": calibration.calibration_states,
                            "steps": [{"q": q_hat_json(t.q), "states": int(t.states), "value": q_hat_json(t.value),
                                       **({"covered": int(t.covered)} if t.covered >= 0 else {})}
                                      for t in calibration.steps]}}
