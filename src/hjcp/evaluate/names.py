"""Controller names: the grammar by which a file name says what ran, its one formatter, and subset labels.

* ``nominal``: pi_nom alone;
* ``member3``: Algorithm 1 with the member of seed 3;
* ``member3_closed_loop``: the same in a calibration mode that also
  calibrates one member (``Mode.for_members``);
* ``ensemble1-5_multiple``: Algorithm 2 over seeds 1..5 (``1+3+5`` for a
  subset that is not a range) with the ``multiple`` strategy, each member
  calibrated on its own (the paper's ``per_member`` mode);
* ``ensemble1-5_multiple_joint``: the same under another calibration mode of
  ``hjcp.safety.modes.MODES`` (its quantiles come from one file per
  ensemble, mode and alpha).

Torch-free: the Snakefile builds its targets from these names.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

from hjcp.core.layout import FIELD_PATTERNS
from hjcp.safety.modes import MODES, PAPER_MODE, fixed_modes, member_suffix_pattern, suffix, suffix_pattern
from hjcp.safety.strategies import pattern as strategy_pattern

SUBSET_PATTERN = FIELD_PATTERNS["subset"]  # a subset label: "1-5", "1+3+5"
CONTROLLER_PATTERN = (rf"nominal|member\d+(?:_(?:{member_suffix_pattern()}))?"
                      rf"|ensemble{SUBSET_PATTERN}_(?:{strategy_pattern()})(?:_(?:{suffix_pattern()}))?")


def controller_pattern(*, rollout: bool) -> str:
    """The controller names whose mode calibrates by rollouts (``rollout``; ``member3_closed_loop_tested``) or
    does not (pi_nom, the paper's mode, the modes computed from scores): a regex, as CONTROLLER_PATTERN."""
    modes = [m for m in MODES if m != PAPER_MODE and MODES[m].closed_loop == rollout and not MODES[m].online]
    members = "|".join(m for m in modes if MODES[m].for_members) or "(?!)"
    ensembles = "|".join(modes) or "(?!)"
    ensemble = rf"ensemble{SUBSET_PATTERN}_(?:{strategy_pattern()})"
    if rollout:
        return rf"member\d+_(?:{members})|{ensemble}_(?:{ensembles})"
    return rf"nominal|member\d+(?:_(?:{members}))?|{ensemble}(?:_(?:{ensembles}))?"


def _ensemble_name(name: str):
    # Built on each call (it is cheap), so that a strategy or mode registered at run time is a valid name too.
    return re.fullmatch(rf"ensemble(?P<subset>{SUBSET_PATTERN})_(?P<strategy>{strategy_pattern()})"
                        rf"(?:_(?P<mode>{suffix_pattern()}))?", name)


@dataclass(frozen=True)
class ControllerSpec:
    kind: str  # "nominal", "member" or "ensemble"
    members: tuple[int, ...] = ()
    strategy: str = ""
    mode: str = PAPER_MODE  # how the members got their quantiles (hjcp.safety.modes.MODES)

    @property
    def name(self) -> str:
        return controller_name(self.kind, self.members, self.strategy, self.mode)

    @property
    def configuration(self) -> str:
        """An ensemble's strategy and mode as one key (``multiple``, ``multiple_joint``), as tables name it."""
        return configuration(self.strategy, self.mode)

    @property
    def members_label(self) -> str:
        return subset_label(self.members) if self.members else ""

    @property
    def quantile_owner(self) -> str:
        """The name under which a mode other than the paper's keeps this controller's quantiles, one file per
        alpha: ``member3_closed_loop``, ``ensemble1-5_joint`` (an ensemble's serve every strategy)."""
        if self.mode == PAPER_MODE:
            raise ValueError(f"{self.name}: the paper's mode keeps one quantile file per member")
        return owner_name(self.kind, self.members, self.mode)

    @property
    def quantiles_per_member(self) -> bool:
        """Whether the controller reads one quantile file per member (the paper's mode) or one for the ensemble."""
        return self.mode == PAPER_MODE


NOMINAL_NAME = "nominal"


def controller_name(kind: str, members: Sequence[int] = (), strategy: str = "", mode: str = PAPER_MODE) -> str:
    """The one formatter of controller names, the inverse of ``parse_controller``: ``nominal``, ``member3``,
    ``member3_closed_loop``, ``ensemble1-5_multiple``, ``ensemble1+3_single_joint``."""
    if kind == "nominal":
        return NOMINAL_NAME
    members = tuple(members)
    if kind == "member":  # its seed, or a Snakemake wildcard such as "{seed}"
        if len(members) != 1:
            raise ValueError(f"a member controller has one seed, got {list(members)}")
        return f"member{members[0]}{suffix(mode)}"
    if kind == "ensemble":
        if not strategy:
            raise ValueError("an ensemble controller names its strategy")
        return f"ensemble{subset_label(members)}_{configuration(strategy, mode)}"
    raise ValueError(f"controller kind {kind!r}: expected 'nominal', 'member' or 'ensemble'")


def member_name(seed: int, mode: str = PAPER_MODE) -> str:
    """``member3`` (Algorithm 1 with the member of seed 3), or ``member3_closed_loop`` in another mode."""
    return controller_name("member", (seed,), mode=mode)


def ensemble_name(members: Sequence[int], strategy: str, mode: str = PAPER_MODE) -> str:
    """``ensemble1-5_multiple``, ``ensemble1-5_multiple_joint``: Algorithm 2 over ``members``."""
    return controller_name("ensemble", members, strategy, mode)


def owner_name(kind: str, members: Sequence[int] | str, mode: str | None = None) -> str:
    """Whose quantiles a mode other than the paper's keeps in one file per alpha: ``member3_closed_loop``,
    ``ensemble1-5_joint`` (an ensemble's serve every strategy). Without ``mode``: ``member3``, ``ensemble1-5``,
    the owner as the closed-loop rule's wildcard names it."""
    label = members if isinstance(members, str) else subset_label(members)  # a label, or a "{subset}" pattern
    if kind not in ("member", "ensemble") or kind == "member" and not re.fullmatch(r"\d+", label):
        raise ValueError(f"a quantile owner is one member or an ensemble, got {kind} {label}")
    what = f"{kind}{label}"
    return what if mode is None else f"{what}_{mode}"


def parse_owner(owner: str) -> tuple[str, tuple[int, ...]]:
    """``member3`` -> ``("member", (3,))``; ``ensemble1-5`` -> ``("ensemble", (1, 2, 3, 4, 5))``."""
    member = re.fullmatch(r"member(\d+)", owner)
    if member:
        return "member", (int(member.group(1)),)
    if owner.startswith("ensemble"):
        return "ensemble", parse_subset(owner[len("ensemble"):])
    raise ValueError(f"quantile owner {owner!r}: expected 'member<seed>' or 'ensemble<subset>'")


def configuration(strategy: str, mode: str = PAPER_MODE) -> str:
    """The key of an ensemble configuration: the strategy, then the mode's suffix (none for the paper's)."""
    return f"{strategy}{suffix(mode)}"


def parse_configuration(key: str) -> tuple[str, str]:
    """``multiple_joint`` -> ``("multiple", "joint")``; ``multiple`` -> ``("multiple", "per_member")``: the
    inverse of ``configuration``."""
    for mode in fixed_modes():
        if suffix(mode) and key.endswith(suffix(mode)):
            return key[:-len(suffix(mode))], mode
    return key, PAPER_MODE


def configuration_label(key: str) -> str:
    """``multiple_joint`` -> ``multiple, joint``: a configuration key as tables and legends print it."""
    strategy, mode = parse_configuration(key)
    return strategy if mode == PAPER_MODE else f"{strategy}, {mode}"


def subset_label(seeds: Sequence[int]) -> str:
    """``[1, 2, 3]`` -> ``"1-3"`` (the paper's notation); ``[1, 3, 5]`` -> ``"1+3+5"``."""
    seeds = sorted(int(s) for s in seeds)
    if len(seeds) > 1 and seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}-{seeds[-1]}"
    return "+".join(map(str, seeds))


def parse_subset(label: str | Sequence[int]) -> tuple[int, ...]:
    """``"1-3"`` -> ``(1, 2, 3)``; ``"1+3+5"`` or ``[1, 3, 5]`` -> ``(1, 3, 5)``."""
    if not isinstance(label, str):
        seeds = tuple(sorted(int(s) for s in label))
    elif re.fullmatch(r"\d+-\d+", label):
        lo, hi = map(int, label.split("-"))
        if hi < lo:
            raise ValueError(f"subset {label!r}: the range is empty")
        seeds = tuple(range(lo, hi + 1))
    elif re.fullmatch(r"\d+(\+\d+)*", label):
        seeds = tuple(sorted(int(s) for s in label.split("+")))
    else:
        raise ValueError(f"subset {label!r}: write a range '1-3' or a list '1+3+5'")
    if len(set(seeds)) != len(seeds) or not seeds:
        raise ValueError(f"subset {label!r}: members must be distinct and at least one")
    return seeds


def parse_controller(name: str) -> ControllerSpec:
    if name == NOMINAL_NAME:
        return ControllerSpec("nominal")
    member = re.fullmatch(rf"member(?P<seed>\d+)(?:_(?P<mode>{member_suffix_pattern()}))?", name)
    if member:
        return ControllerSpec("member", (int(member["seed"]),), mode=member["mode"] or PAPER_MODE)
    match = _ensemble_name(name)
    if match:
        return ControllerSpec("ensemble", parse_subset(match["subset"]), match["strategy"],
                              match["mode"] or PAPER_MODE)
    raise ValueError(f"controller {name!r}: expected 'nominal', 'member<seed>', 'member<seed>_<mode>', "
                     f"'ensemble<subset>_<strategy>' or "
                     f"'ensemble<subset>_<strategy>_<mode>' (modes: {suffix_pattern().replace('|', ', ')})")
