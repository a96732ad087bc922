"""Closed-loop calibration: thresholds from the states at which the deployed filter releases pi_nom.

Lemma 1 covers states drawn like the calibration set, one visited state of a
q = 0 switching trajectory. The filter applies its bound elsewhere: at
``x_next = f(x, pi_nom(x))`` on the steps where the bound released pi_nom.
Write ``P_q`` for the law of that state when the filter is deployed at
threshold ``q`` (multiplier ``q`` of the scales ``sigma_j`` for an ensemble):
one trial from the system's initial law, one of its nominal steps drawn
uniformly, the state after it. The score of a state is
``s = max(0, max_j (V_j - V*_j) / sigma_j)``, ``V*_j`` from member j's own
pi_safe: for one member the paper's score, for an ensemble every bound at once,
so the bound that released pi_nom holds whenever ``s <= q``. The coverage that
matters is ``c(q) = P_{x ~ P_q}(s(x) <= q)``: the deployed bound on the deployed
filter's own release states. Two procedures, two modes:

**``closed_loop``, a monotone fixed point.** ``q_0`` is the open-loop quantile;
``q_{k+1} = max(q_k, Q_k)`` with ``Q_k`` the split-conformal quantile at alpha of
the scores of fresh draws from ``P_{q_k}``, until ``Q_k <= q_k (1 + tolerance)``
or ``max_iterations``; then ``q_hat = max(q_K, Q)`` with ``Q`` the quantile of a
final fresh stream from ``P_{q_K}``. Guarantee: Lemma 1 holds exactly for the
final stream, so a fresh ``x ~ P_{q_K}`` has ``s(x) <= Q <= q_hat`` with
probability at least ``1 - alpha``. The filter is deployed at ``q_hat >= q_K``,
whose release law ``P_{q_hat}`` is not ``P_{q_K}`` unless ``Q <= q_K``: the
guarantee is for the last iterate's law, not for the deployed filter's, so at
deployment the mode is a heuristic, and the audit's (b) measures it. (The plain iteration ``q_{k+1} = Q_k`` can cycle: a high q
releases only at high-V states, whose residuals are small, and the next q is
low; the maximum makes the sequence monotone and so convergent.)

**``closed_loop_tested``, fixed-sequence tests (Learn then Test).** Candidate
thresholds ``q_1 > q_2 > ...`` (the open-loop quantiles at ``alpha`` times
``CANDIDATE_LEVELS``) are tested in order, each on a fresh stream of its own
(one per open-loop level and trial count, which the alphas that test the same
candidate share: one rollout serves them all):
``H_j: c(q_j) < 1 - alpha`` is rejected when the covered count ``T`` of ``n``
release states from ``P_{q_j}`` has ``P(Binomial(n, 1 - alpha) >= T) <= delta``.
The first candidate not rejected stops the sequence; ``q_hat`` is the last one
rejected (``+inf``, pi_nom never released, if the first is not). A candidate
whose stream gives no release state has p = 1: nothing shows its coverage,
so it is not rejected and stops the sequence. Guarantee: with
probability at least ``1 - delta`` over the calibration streams, the deployed
threshold has ``c(q_hat) >= 1 - alpha`` on its own release law, exactly: each
test is exact for that candidate's law, and fixed-sequence testing keeps the
family-wise error at ``delta`` (Angelopoulos et al., 2021). The price is power:
a candidate passes only when its coverage is clearly above ``1 - alpha``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from hjcp.core.conformal import conformal_quantile
from hjcp.core.protocols import NOMINAL

# closed_loop_tested's candidates: the open-loop quantiles at alpha times these, most conservative first.
CANDIDATE_LEVELS = (1 / 8, 1 / 4, 1 / 2, 1, 3 / 2, 2, 3)


@dataclass(frozen=True)
class ClosedLoopSettings:
    """Release states per iteration (or per tested candidate) and of the final stream, the iterations at most,
    when two iterates count as a fixed point, and the tested mode's level."""

    trials: int = 1000
    max_iterations: int = 4
    tolerance: float = 0.02
    final_trials: int = 2000
    delta: float = 0.05

    def __post_init__(self):
        for name in ("trials", "max_iterations", "final_trials"):
            value = getattr(self, name)
            if int(value) != value or value < 1:
                raise ValueError(f"closed-loop {name} must be a positive integer, got {value!r}")
        if not 0 <= self.tolerance < 1:
            raise ValueError(f"closed-loop tolerance must be in [0, 1), got {self.tolerance!r}")
        if not 0 < self.delta < 1:
            raise ValueError(f"closed-loop delta must be in (0, 1), got {self.delta!r}")

    @classmethod
    def from_config(cls, section: dict) -> ClosedLoopSettings:
        """The settings of a config's ``deployment`` section, whose ``modes`` say where they apply."""
        return cls(**{k: v for k, v in section.items() if k != "modes"})


def conformal_trials(alpha: float) -> int:
    """Trials for a conformal quantile at alpha to be finite with room: twice the ``1 / alpha - 1`` states
    below which the rank ``ceil((n + 1)(1 - alpha))`` exceeds n."""
    return int(math.ceil(2 / float(alpha)))


def test_trials(alpha: float, delta: float) -> int:
    """Trials for an exact test at ``delta`` to be able to show coverage >= 1 - alpha at all, with room: 1.5
    times the ``log(delta) / log(1 - alpha)`` states that must all be covered for the smallest p-value to
    reach delta."""
    return int(math.ceil(1.5 * math.log(delta) / math.log1p(-float(alpha))))


@dataclass(frozen=True)
class Step:
    q: float  # the threshold deployed on this stream
    states: int  # release states it gave (trials with at least one nominal step)
    value: float  # closed_loop: the quantile at alpha of their scores; closed_loop_tested: the test's p-value
    covered: int = -1  # closed_loop_tested: how many of the states the bound at q covered


@dataclass(frozen=True)
class ClosedLoopCalibration:
    q_hat: float  # the deployed multiplier
    steps: tuple[Step, ...]
    converged: bool  # closed_loop: a fixed point was reached; closed_loop_tested: some candidate was rejected
    calibration_states: int | None  # closed_loop: the final stream's states (Lemma 1's n); tested: None


def pick_release_steps(sources: torch.Tensor, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """Per trial with a nominal step, one of its nominal steps drawn uniformly: ``(trials, steps)``.

    ``sources`` is a recorded rollout's ``(horizon, n)`` acting policies (``ENDED`` steps are not nominal)."""
    nominal = sources == NOMINAL
    counts = nominal.sum(0)
    trials = (counts > 0).nonzero().squeeze(1)
    u = torch.rand(trials.numel(), generator=generator, device=generator.device, dtype=torch.float64)
    pick = (u * counts[trials].double().to(u.device)).long().to(sources.device)  # the pick-th nominal step
    rank = nominal[:, trials].long().cumsum(0) - 1
    steps = ((rank == pick[None]) & nominal[:, trials]).float().argmax(0)
    return trials, steps


@torch.inference_mode()
def release_states(env, controller, x0: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """Draws from the release law of ``controller`` deployed from ``x0``: the state after one uniformly drawn
    nominal step of each trial that has one."""
    from hjcp.core.rollout import simulate

    out = simulate(env, controller, x0, record=True)
    trials, steps = pick_release_steps(out.sources, generator)
    return out.states[steps + 1, trials]


@torch.inference_mode()
def simultaneous_scores(env, members: Sequence, scales: Sequence[float], x: torch.Tensor,
                        horizon: int | None = None) -> np.ndarray:
    """``max(0, max_j (V_j(x) - V*_j(x)) / sigma_j)`` per row of ``x``."""
    from hjcp.safety.calibration import residuals_at

    if x.shape[0] == 0:
        return np.zeros(0)
    r = residuals_at(env, members, x, horizon)
    r = torch.stack([r[:, j] / float(s) for j, s in enumerate(scales)], dim=1)  # column by column, as ever
    return r.max(dim=1).values.clamp(min=0).double().cpu().numpy()


# (stage, key) -> (initial states, step pick) generators; key: an iteration, or a tested candidate's (level, trials)
Generators = Callable[[str, "int | tuple[int, int]"], tuple[torch.Generator, torch.Generator]]


def _scores_at(env, make_filter, members, scales, q: float, n: int, stream: tuple, horizon) -> np.ndarray:
    initial, pick = stream
    x = release_states(env, make_filter(q), env.sample_initial(int(n), generator=initial), pick)
    return simultaneous_scores(env, members, scales, x, horizon)


def closed_loop_calibration(env, make_filter: Callable[[float], object], members: Sequence, scales: Sequence[float],
                            alpha: float, q0: float, settings: ClosedLoopSettings, generators: Generators,
                            horizon: int | None = None) -> ClosedLoopCalibration:
    """``closed_loop``: the monotone fixed point and the final quantile of the module docstring.

    ``make_filter(q)`` is the filter deployed at multiplier ``q``; ``generators(stage, k)`` gives the
    ``(initial states, step pick)`` generators of iteration ``k`` (``stage`` ``"iterate"``) or of the final
    stream (``"final"``, ``k = 0``), every one a stream of its own."""
    n = max(settings.trials, conformal_trials(alpha))
    n_final = max(settings.final_trials, conformal_trials(alpha))

    def quantile(q, stage, k, trials):
        if math.isinf(q):  # the bound is -inf everywhere: pi_nom is never released, nothing to calibrate
            return q, 0
        scores = _scores_at(env, make_filter, members, scales, q, trials, generators(stage, k), horizon)
        return (float(conformal_quantile(scores, alpha)) if scores.size else q), int(scores.size)

    q, steps, converged = float(q0), [], False
    for k in range(settings.max_iterations):
        found, states = quantile(q, "iterate", k, n)
        steps.append(Step(q=q, states=states, value=found))
        converged = states == 0 or found <= q * (1 + settings.tolerance)
        q = max(q, found)
        if converged:
            break
    final, final_states = quantile(q, "final", 0, n_final)
    return ClosedLoopCalibration(q_hat=max(q, final), steps=tuple(steps) + (Step(q=q, states=final_states,
                                                                                  value=final),),
                                 converged=converged, calibration_states=final_states)


def candidate_levels(open_loop: Callable[[float], float], alpha: float) -> list[tuple[float, int]]:
    """closed_loop_tested's thresholds with their stream keys: ``(q, level)`` for the open-loop quantile ``q``
    at ``alpha * l`` for each ``l`` of ``CANDIDATE_LEVELS`` with ``alpha * l < 1``, finite and distinct, most
    conservative (largest) first; ``level`` is the smallest ``alpha * l`` that gives ``q``, in millionths
    (``alpha_key``). Alphas whose candidates share a level share its stream, and so its rollouts."""
    found: dict[float, int] = {}
    for level in sorted(alpha_key(alpha * l) for l in CANDIDATE_LEVELS):
        if not 0 < level < 1_000_000:  # a level that rounds to 0 or 1 is no miscoverage
            continue
        q = float(open_loop(level / 1_000_000))
        if math.isfinite(q) and q not in found:
            found[q] = level
    return sorted(found.items(), reverse=True)


def candidates(open_loop: Callable[[float], float], alpha: float) -> list[float]:
    """closed_loop_tested's thresholds (``candidate_levels`` without their keys), largest first."""
    return [q for q, _ in candidate_levels(open_loop, alpha)]


def tested_calibration(env, make_filter: Callable[[float], object], members: Sequence, scales: Sequence[float],
                       alpha: float, thresholds: Sequence[float], settings: ClosedLoopSettings,
                       generators: Generators, horizon: int | None = None, *, keys: Sequence[int] | None = None,
                       cache: dict | None = None) -> ClosedLoopCalibration:
    """``closed_loop_tested``: the fixed-sequence tests of the module docstring over ``thresholds`` (largest
    first). Candidate j's stream is ``generators("test", j)``, or with ``keys`` ``generators("test", (keys[j],
    n))`` for its ``n`` trials: a stream that depends on the candidate and its size only, so that other
    alphas testing the same candidate with as many trials reuse its release states' scores from ``cache``
    (a dict kept across the calls of one owner's filter). Each alpha's tests stay exact and its sequence's
    level stays ``delta``, since a fixed sequence keeps its level whatever the dependence between its tests;
    no statement is made jointly over alphas."""
    from scipy import stats

    n = max(settings.trials, test_trials(alpha, settings.delta))
    cached = cache is not None and keys is not None
    q_hat, steps = float("inf"), []
    for j, q in enumerate(thresholds):
        key = j if keys is None else (int(keys[j]), n)
        # The cache holds the stream's scores under its key and the threshold deployed on it, so that a dict
        # reused elsewhere never hands one threshold another's states
        memo = (key, float(q))
        if cached and memo in cache:
            scores = cache[memo]
        else:
            scores = _scores_at(env, make_filter, members, scales, q, n, generators("test", key), horizon)
            if cached:
                cache[memo] = scores
        covered = int((scores <= q).sum())
        # No release state: the stream shows nothing of q's coverage, so the candidate is not passed on no
        # evidence (p = 1) and the sequence stops at it.
        p = float(stats.binom.sf(covered - 1, scores.size, 1 - alpha)) if scores.size else 1.0
        steps.append(Step(q=float(q), states=int(scores.size), value=p, covered=covered))
        if p > settings.delta:
            break
        q_hat = float(q)
    return ClosedLoopCalibration(q_hat=q_hat, steps=tuple(steps), converged=math.isfinite(q_hat),
                                 calibration_states=None)


def alpha_key(alpha: float) -> int:
    """An alpha as a stream key: its value in millionths, so that each alpha of a grid has streams of its own."""
    return int(round(float(alpha) * 1_000_000))


def closed_loop_quantiles(env, members: dict, alphas: Sequence[float], settings: ClosedLoopSettings, *,
                          mode: str = "closed_loop", scores=None, joint=None, horizon: int | None = None,
                          device="cpu") -> dict[float, dict]:
    """alpha -> the quantile record (``hjcp.safety.modes.closed_loop_record``) in ``mode`` (``closed_loop`` or
    ``closed_loop_tested``) of one member (``members`` holds one, with its calibration ``scores``) or of an
    ensemble (several, with the joint mode's ``joint``: its scales, and its multiplier's open-loop quantiles).
    The ensemble is deployed with ``multiple``, the paper's strategy."""
    from hjcp.core.seeding import stream
    from hjcp.safety.filters import EnsembleFilter, SwitchingFilter
    from hjcp.safety.modes import closed_loop_record

    seeds = list(members)
    ordered = [members[s] for s in seeds]
    if len(seeds) == 1:
        if scores is None:
            raise ValueError("a member's closed-loop calibration starts from its calibration scores")
        (member,) = ordered
        scales = [1.0]
        open_loop = lambda a: conformal_quantile(scores, a)  # noqa: E731
        make = lambda q: SwitchingFilter(member, q, env=env)  # noqa: E731
        name, key = f"{mode}-member", int(seeds[0])
    else:
        if joint is None:
            raise ValueError("an ensemble's closed-loop calibration takes the joint mode's scales and multiplier")
        scales = [float(s) for s in joint.sigma]
        open_loop = lambda a: conformal_quantile(joint.scores, a)  # noqa: E731
        make = lambda q: EnsembleFilter(ordered, [s * q for s in scales], "multiple", env=env)  # noqa: E731
        name, key = f"{mode}-ensemble", sum(1 << int(s) for s in seeds)

    records, cache = {}, {}
    for alpha in alphas:
        def generators(stage, k, alpha=alpha):
            # closed_loop: iteration k at this alpha; closed_loop_tested: candidate level and trials, no alpha
            keys = (key, *k) if isinstance(k, tuple) else (key, k, alpha_key(alpha))
            return (stream(f"{name}-{stage}", *keys, device=device),
                    stream(f"{name}-{stage}-pick", *keys, device=device))

        if mode == "closed_loop_tested":
            found = candidate_levels(open_loop, alpha)
            result = tested_calibration(env, make, ordered, scales, alpha, [q for q, _ in found], settings,
                                        generators, horizon, keys=[level for _, level in found], cache=cache)
        else:
            result = closed_loop_calibration(env, make, ordered, scales, alpha, float(open_loop(alpha)), settings,
                                             generators, horizon)
        records[float(alpha)] = closed_loop_record(mode, seeds, scales, result, alpha)
    return records
