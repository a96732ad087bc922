"""Why an ensemble fails where each of its members alone succeeds: counts, on common initial states.

A trial is diagnosed when the ensemble violates from an initial state from
which every member, alone under Algorithm 1, does not. For each such trial we
count which member's bound released pi_nom (the argmax member at
``x_next``) on the nominal steps among the last ``window`` steps before the
failure, how often control switched between policies, and how often the
active safe member changed (consecutive safe steps of different members,
with nominal steps between them skipped), and how often the member that
acted right after a release was not the member whose bound released it.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass

import torch

from hjcp.core.protocols import NOMINAL
from hjcp.safety.filters import EnsembleFilter
from hjcp.core.rollout import simulate
from hjcp.safety.strategies import STRATEGIES, Strategy


def active_member_changes(sources: torch.Tensor) -> int:
    """In one trial's per-step sources, how often the safe member differs from the previous safe step's."""
    safe = sources[sources >= 0]
    return int((safe[1:] != safe[:-1]).sum()) if safe.numel() > 1 else 0


def releases(filt: EnsembleFilter, states: torch.Tensor, sources: torch.Tensor, first: int, last: int) -> Counter:
    """Per member, the nominal steps in ``[first, last)`` of one trial that its bound released.

    ``states`` is the trial's ``(horizon + 1, 10)`` record; after a nominal step
    ``t`` the trial was at ``x_next = states[t + 1]``, where the releasing
    member is the argmax of the lower bounds.
    """
    steps = [t for t in range(max(first, 0), last) if int(sources[t]) == NOMINAL]
    if not steps:
        return Counter()
    bounds = filt.lower_bounds(states[torch.tensor(steps) + 1])
    return Counter(int(j) for j in bounds.argmax(0))


def handoffs(filt: EnsembleFilter, states: torch.Tensor, sources: torch.Tensor, last: int) -> tuple[int, int]:
    """In one trial's first ``last`` steps: the safe steps that follow a nominal one, and how many of them a
    member other than the one whose bound released that nominal step acted on.

    The second count is the certificate gap: the release at step ``t - 1`` said that ``states[t]`` is safe
    under the releasing member's own pi_safe, and at step ``t`` another member's pi_safe acted instead.
    """
    steps = [t for t in range(1, last) if int(sources[t]) >= 0 and int(sources[t - 1]) == NOMINAL]
    if not steps:
        return 0, 0
    index = torch.tensor(steps)
    releaser = filt.lower_bounds(states[index]).argmax(0)
    return len(steps), int((sources[index] != releaser).sum())


class SplitFilter(EnsembleFilter):
    """Algorithm 2 with its two choices made separately, to measure which of them fails.

    ``release``: the member whose bound alone decides whether pi_nom acts, or None for the paper's rule (any
    member's bound, the argmax). ``fallback``: the member whose pi_safe acts otherwise, or None for the paper's
    ``multiple`` (the argmax, re-chosen every step). ``SplitFilter(m, q)`` is the ``multiple`` ensemble, and
    ``release = fallback = j`` is member j's Algorithm 1.
    """

    def __init__(self, members, quantiles, *, release: int | None = None, fallback: int | None = None, env=None):
        for name, j in (("release", release), ("fallback", fallback)):
            if j is not None and not 0 <= j < len(members):
                raise ValueError(f"{name} = {j} names no member of {len(members)}")
        paper = STRATEGIES["multiple"]
        choose = paper.choose if fallback is None else lambda bounds, best, active: torch.full_like(best, fallback)
        split = Strategy(f"split(release={release}, fallback={fallback})", "Algorithm 2's two choices apart", choose,
                         False, release=paper.release if release is None else lambda bounds: bounds[release])
        super().__init__(members, quantiles, split, env=env)
        self.release, self.fallback = release, fallback


def decompose(env, members: Sequence, quantiles: Sequence[float], x0: torch.Tensor) -> list[dict]:
    """Violation and success of each split: any member's release with each member's pi_safe as the one
    fallback, and each member's release with the paper's argmax fallback (common initial states)."""
    rows = []
    splits = [(None, j) for j in range(len(members))] + [(j, None) for j in range(len(members))]
    for release, fallback in splits:
        out = simulate(env, SplitFilter(members, quantiles, release=release, fallback=fallback, env=env), x0)
        rows.append({"release": release, "fallback": fallback, "violated": int(out.violated.sum()),
                     "succeeded": int(out.success.sum()), "trials": len(out),
                     "safe_share": out.safe_steps.sum().item() / max(out.steps.sum().item(), 1)})
    return rows


@dataclass(frozen=True)
class Diagnosis:
    trials: int  # trials the ensemble fails and every member passes
    releases: Counter  # member index -> nominal steps it released in the window before failure
    released_steps: int  # nominal steps in those windows
    switches: int  # changes of the acting policy, over the diagnosed trials
    member_changes: int  # changes of the active safe member, over the diagnosed trials
    window: int
    handoffs: int = 0  # safe steps right after a nominal one, over the diagnosed trials
    mismatched: int = 0  # of those, the steps where a member other than the releasing one acted


@torch.inference_mode()
def diagnose(env, ensemble: EnsembleFilter, members: Sequence[EnsembleFilter], x0: torch.Tensor,
             window: int = 10) -> Diagnosis:
    """Run the ensemble and each member alone on ``x0`` and count the ensemble-only failures' anatomy."""
    out = simulate(env, ensemble, x0, record=True)
    alone_pass = torch.ones_like(out.violated)
    for m in members:
        alone_pass &= ~simulate(env, m, x0).violated
    picked = (out.violated & alone_pass).nonzero().squeeze(1)
    total, released, member_changes, handed, mismatched = Counter(), 0, 0, 0, 0
    for i in picked.tolist():
        end = int(out.steps[i])  # the failure is the state after the last step
        counts = releases(ensemble, out.states[:, i], out.sources[:, i], end - window, end)
        total.update(counts)
        released += sum(counts.values())
        member_changes += active_member_changes(out.sources[:end, i])
        h, m = handoffs(ensemble, out.states[:, i], out.sources[:, i], end)
        handed, mismatched = handed + h, mismatched + m
    return Diagnosis(trials=int(picked.numel()), releases=total, released_steps=released,
                     switches=int(out.switches[picked].sum()), member_changes=member_changes, window=window,
                     handoffs=handed, mismatched=mismatched)
