"""Calibrated safety filters: Algorithm 1 (one member) and Algorithm 2 (an ensemble)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch

from hjcp.core.protocols import NOMINAL, Controller, Decision, Member
from hjcp.safety.strategies import Strategy, strategy as lookup_strategy
from hjcp.core.protocols import Env


class EnsembleFilter(Controller):
    """pi_sw_ensemble, the paper's Algorithm 2, batched over trials.

    At every step, with ``x_next = f(x, pi_nom(x))`` and the calibrated lower
    bounds ``v_j = V_j(x_next) - q_j``:

    * if ``max_j v_j > 0``, pi_nom acts and the active member is released;
    * otherwise ``multiple`` lets ``argmax_j v_j`` act, re-chosen every step,
      and ``single`` keeps the member that became active at the first unsafe
      step until the next release, choosing ``argmax_j v_j`` only when none is
      active; ``committed`` (ours) is ``single`` except that a release makes the
      member that vouched for pi_nom, ``argmax_j v_j``, the active one, so the
      member that acts next is the one whose bound allowed the nominal step;
      ``unanimous`` (ours) is ``multiple`` except that pi_nom acts only when
      ``min_j v_j > 0``; ``confident`` (ours) is ``multiple`` except that the
      member that acts is ``argmax_j V_j(x) - q_j``, the one whose bound on its
      own pi_safe from the current state is largest.

    This follows the algorithm box. The paper's prose describes ``single``'s
    release differently: there the active member ``j*`` is kept until *its
    own* bound ``v_{j*}`` turns positive, whereas here (as in the box) any
    member's positive bound hands control back to pi_nom. The two differ only
    on steps where some other member, not ``j*``, judges the nominal step safe.

    A sticky strategy (``single``, ``committed``) keeps its active member per trial; ``reset(n)`` clears it.
    Ties in the argmax go to the lowest member index. A quantile of ``+inf``
    (the conformal rank exceeded the calibration set) makes that member's
    bound ``-inf``: it never vouches for pi_nom. A NaN bound makes the step unsafe where it is evaluated.
    Under the paper's release a strategy that commits to no member evaluates a row's members only until one
    vouches (``_release_bounds``), so the NaN bound of a member asked after the voucher is never computed and
    the release stands; with every bound evaluated (a batch's first step, ``unanimous``, ``committed``) it
    does not.

    Parameters
    ----------
    members: objects with ``value(x) -> (n,)`` and ``action(x) -> (n, 2)``.
    quantiles: one calibrated ``q_hat_j(alpha)`` per member.
    strategy: a name in ``hjcp.safety.strategies.STRATEGIES``: the paper's ``"multiple"`` and ``"single"``, or ours;
        or a ``Strategy`` outside the registry (a diagnostic, such as ``hjcp.lab.ensemble_failures.SplitFilter``'s).
    env: supplies pi_nom and the one-step prediction ``f`` (an ``hjcp.systems.Env``).
        Defaults to the first member's ``env`` attribute; members without one need it given.
    """

    def __init__(
        self,
        members: Sequence[Member],
        quantiles: Sequence[float],
        strategy: str | Strategy = "multiple",
        *,
        env: Env | None = None,
    ):
        members = list(members)
        quantiles = [float(q) for q in quantiles]
        if not members:
            raise ValueError("an ensemble needs at least one member")
        if len(quantiles) != len(members):
            raise ValueError(f"got {len(members)} members but {len(quantiles)} quantiles")
        if any(math.isnan(q) for q in quantiles):
            raise ValueError(f"quantiles must not be NaN, got {quantiles}")
        self._strategy = strategy if isinstance(strategy, Strategy) else lookup_strategy(strategy)
        for j, m in enumerate(members):
            if not isinstance(m, Member):
                raise TypeError(f"member {j} ({type(m).__name__}) lacks value(x) and action(x)")
        self.members = members
        self.quantiles = quantiles
        self.strategy = self._strategy.name
        if env is None:
            env = getattr(members[0], "env", None)
            if env is None:
                raise TypeError("EnsembleFilter: its members carry no env; pass env= (the system they guard)")
        self.env = env
        self._active: torch.Tensor | None = None
        self._ask_order: list[int] | None = None  # the order in which _release_bounds asks the members

    def reset(self, n: int) -> None:
        self._active = torch.full((int(n),), NOMINAL, dtype=torch.long)
        self._ask_order = None

    def lower_bounds(self, x_next: torch.Tensor) -> torch.Tensor:
        """``(M, n)`` calibrated lower bounds ``V_j(x_next) - q_j``."""
        return torch.stack([m.value(x_next) - q for m, q in zip(self.members, self.quantiles)])

    def _release_bounds(self, x_next: torch.Tensor) -> torch.Tensor:
        """``lower_bounds`` as a strategy that ``reads_first_voucher_only`` reads them: each row's members are
        evaluated only until the first whose bound is > 0, and a later member's bound there reads ``-inf``.

        Under the paper's release such a row goes to pi_nom whatever the later bounds are, and the strategy
        reads nothing else there; every bound of a row that no member vouches for is evaluated. On a batch's
        first step every bound is, and the members are then asked in the order of how many of those rows each
        vouched for (ties: the lower index), so that the member that vouches most is usually the only one
        evaluated: about 1.2 member evaluations per step instead of 5 for the full ensemble (docs/measurements.md).
        """
        if self._ask_order is None:
            bounds = self.lower_bounds(x_next)
            vouches = (bounds > 0).sum(dim=1).tolist()
            self._ask_order = sorted(range(len(self.members)), key=lambda j: (-vouches[j], j))
            return bounds
        n = x_next.shape[0]
        bounds = x_next.new_full((len(self.members), n), -math.inf)
        pending = torch.arange(n, device=x_next.device)  # the rows that no member has vouched for yet
        for j in self._ask_order:
            if pending.numel() == 0:
                break
            bound = self.members[j].value(x_next if pending.numel() == n else x_next[pending]) - self.quantiles[j]
            bounds[j, pending] = bound.to(bounds.dtype)
            pending = pending[~(bound > 0)]
        return bounds

    def decide(self, x: torch.Tensor, rows: torch.Tensor | None = None) -> Decision:
        u_nom = self.env.nominal_action(x)
        x_next = self.env.step(x, u_nom)
        lazy = self._strategy.reads_first_voucher_only
        bounds = self._release_bounds(x_next) if lazy else self.lower_bounds(x_next)
        best_bound, best = bounds.max(dim=0)
        release = self._strategy.release
        needs_safe = ~((best_bound if release is None else release(bounds)) > 0)  # NaN bounds count as unsafe
        sticky = self._strategy.sticky
        active = self._active_rows(rows, x) if sticky else None
        if self._strategy.choose_here:  # each member's bound on its own pi_safe from x, not on pi_nom's x_next
            here = self.lower_bounds(x)
            chosen = self._strategy.choose(here, here.argmax(dim=0), active)
        else:
            chosen = self._strategy.choose(bounds, best, active)
        source = torch.where(needs_safe, chosen, torch.full_like(chosen, NOMINAL))
        if sticky:
            released = best if self._strategy.commits else torch.full_like(best, NOMINAL)
            self._store_active(rows, torch.where(needs_safe, chosen, released))

        u = u_nom.clone()
        for j, member in enumerate(self.members):
            idx = (source == j).nonzero().squeeze(1)
            if idx.numel():
                u[idx] = member.action(x[idx]).to(u.dtype)
        return Decision(u, source)

    def _active_rows(self, rows: torch.Tensor | None, x: torch.Tensor) -> torch.Tensor:
        if self._active is None:
            raise RuntimeError("call reset(n) before the first step of a batch")
        if self._active.device != x.device:
            self._active = self._active.to(x.device)
        active = self._active if rows is None else self._active[rows]
        if active.shape[0] != x.shape[0]:
            raise ValueError(f"the batch holds {self._active.shape[0]} trials but x has {x.shape[0]} rows")
        return active

    def _store_active(self, rows: torch.Tensor | None, source: torch.Tensor) -> None:
        if rows is None:
            self._active = source.clone()
        else:
            self._active[rows] = source

    def __repr__(self) -> str:
        return f"EnsembleFilter({len(self.members)} members, strategy={self.strategy!r})"


class SwitchingFilter(EnsembleFilter):
    """pi_sw, the paper's Algorithm 1: pi_nom while ``V(f(x, pi_nom(x))) - q > 0``, else pi_safe.

    It is Algorithm 2 with a single member, where both strategies coincide.
    ``q = 0`` gives the training-time switching rule.
    """

    def __init__(self, member: Member, q: float, *, env: Env | None = None):
        super().__init__([member], [q], "multiple", env=env)

    def __repr__(self) -> str:
        return f"SwitchingFilter(q={self.quantiles[0]:g})"
