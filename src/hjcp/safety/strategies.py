"""Ensemble switching strategies of Algorithm 2, one registry entry each.

A strategy says which member's pi_safe acts on a step where no member's
calibrated bound vouches for pi_nom. Everything that names strategies follows
from ``STRATEGIES``: ``EnsembleFilter``, the controller names and their
wildcard pattern, the config check (the schema leaves the names to this
registry), Tables 1 and 2, and Fig. 3a. Adding a strategy is one entry here.

Importing this module needs no torch: the choosers only call tensor methods.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class Strategy:
    name: str
    description: str
    # (bounds (M, n), best (n,) = argmax_j bounds, active (n,) or None) -> (n,) the member that acts
    choose: Callable
    sticky: bool  # keeps a per-trial active member (``active``: a member index, or < 0 for none)
    # (bounds (M, n)) -> (n,): pi_nom acts where this is > 0. The paper's rule is the largest bound (any member
    # vouches); a stricter rule is a smaller aggregate.
    release: Callable | None = None  # None: the largest bound
    # Choose among the bounds at the current state x, V_j(x) - q_j (each member's own pi_safe from here),
    # instead of at pi_nom's x_next.
    choose_here: bool = False
    # On a step where pi_nom acts, a committing strategy makes the member whose bound released it (the argmax)
    # the active one; otherwise a release clears the active member. Only a sticky strategy can commit.
    commits: bool = False

    def __post_init__(self):
        if self.commits and not self.sticky:
            raise ValueError(f"strategy {self.name!r}: only a sticky strategy can commit to a member")

    @property
    def reads_first_voucher_only(self) -> bool:
        """Whether, on a step that pi_nom takes, the strategy reads no bound but the one that vouched for it: the
        paper's release (any member's bound > 0) on a strategy that commits to no member. The filter then leaves
        the members after a row's first voucher unevaluated there (``EnsembleFilter._release_bounds``)."""
        return self.release is None and not self.commits


def _multiple(bounds, best, active):
    return best


def _single(bounds, best, active):
    return best.where(active < 0, active)  # keep the active member; choose the argmax only when none is


def _every_member(bounds):
    return bounds.min(dim=0).values


# In the paper's order, then ours, which the tables and figures follow. Ours are measured hypotheses, not
# defaults: on the EPYC's draw each did worse than multiple (docs/measurements.md, "Which of Algorithm 2's
# choices fails").
STRATEGIES = {s.name: s for s in (
    Strategy("multiple", "the member with the largest calibrated bound acts, re-chosen every step", _multiple, False),
    Strategy("single", "the member chosen at the first unsafe step acts until pi_nom is released", _single, True),
    # Why: the bound that releases pi_nom is about its own member's pi_safe from x_next, yet the paper's
    # strategies then fall back on whichever member has the largest bound, so the certificate that allowed
    # the step is not the policy that follows it. Here the fallback is the member that vouched: each stretch
    # between releases is that member's own Algorithm 1.
    Strategy("committed", "the member whose bound last released pi_nom acts until the next release",
             _single, True, commits=True),
    # Why: the argmax release lets the member that overestimates most hand control to pi_nom, and each bound
    # holds alone with probability 1 - alpha. Here every member must vouch, so pi_nom acts only where the
    # bound of each member, and hence of at least one whose bound holds, says x_next is safe.
    Strategy("unanimous", "pi_nom acts only when every member's bound vouches for it; otherwise as multiple",
             _multiple, False, release=_every_member),
    # Why: the paper's argmax ranks members by their bound on pi_nom's next state, which says nothing of how
    # safe each member's own pi_safe is from here; V_j(x) = Q_j(x, pi_safe_j(x)) is that.
    Strategy("confident", "the member whose bound on its own pi_safe from the current state is largest acts",
             _multiple, False, choose_here=True),
)}


def ordered(names) -> list[str]:
    """``names`` in the registry's order."""
    return [name for name in STRATEGIES if name in set(names)]


def strategy(name: str) -> Strategy:
    if name not in STRATEGIES:
        raise ValueError(f"unknown strategy {name!r}; known strategies: {list(STRATEGIES)}")
    return STRATEGIES[name]


def config_problems(config: dict) -> list[str]:
    """What in a validated config names a strategy this registry lacks, one message per problem."""
    problems = [f"evaluation.strategies: unknown strategy {name!r}; known strategies: {list(STRATEGIES)}"
                for name in config["evaluation"]["strategies"] if name not in STRATEGIES]
    for policy in config["certify"]["policies"]:
        if not policy.startswith("ensemble"):
            continue
        # ensemble<subset>_<strategy>[_<mode>]: a subset label has no underscore; the mode is checked where
        # controller names are parsed (hjcp.evaluate.cells), which this module does not import.
        rest = policy.partition("_")[2]
        if not any(rest == name or rest.startswith(name + "_") for name in STRATEGIES):
            problems.append(f"certify.policies entry {policy!r}: unknown strategy {rest.partition('_')[0]!r}; "
                            f"known strategies: {list(STRATEGIES)}")
    return problems


def pattern() -> str:
    """The strategy alternatives of a controller-name regex."""
    return "|".join(STRATEGIES)
