"""Controller names: the grammar by which a file name says what ran, and the labels of subsets and alphas.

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

from hjcp.safety.modes import MODES, PAPER_MODE, member_suffix_pattern, suffix, suffix_pattern
from hjcp.safety.strategies import pattern as strategy_pattern

CONTROLLER_PATTERN = (rf"nominal|member\d+(?:_(?:{member_suffix_pattern()}))?"
                      rf"|ensemble\d+(?:(?:-|\+)\d+)*_(?:{strategy_pattern()})(?:_(?:{suffix_pattern()}))?")


def _ensemble_name(name: str):
    # Built on each call (it is cheap), so that a strategy or mode registered at run time is a valid name too.
    return re.fullmatch(rf"ensemble(?P<subset>\d+(?:(?:-|\+)\d+)*)_(?P<strategy>{strategy_pattern()})"
                        rf"(?:_(?P<mode>{suffix_pattern()}))?", name)


@dataclass(frozen=True)
class ControllerSpec:
    kind: str  # "nominal", "member" or "ensemble"
    members: tuple[int, ...] = ()
    strategy: str = ""
    mode: str = PAPER_MODE  # how the members got their quantiles (hjcp.safety.modes.MODES)

    @property
    def name(self) -> str:
        if self.kind == "nominal":
            return "nominal"
        if self.kind == "member":
            return f"member{self.members[0]}{suffix(self.mode)}"
        return f"ensemble{subset_label(self.members)}_{self.configuration}"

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
        what = f"member{self.members[0]}" if self.kind == "member" else f"ensemble{self.members_label}"
        return f"{what}_{self.mode}"

    @property
    def quantiles_per_member(self) -> bool:
        """Whether the controller reads one quantile file per member (the paper's mode) or one for the ensemble."""
        return self.mode == PAPER_MODE


def configuration(strategy: str, mode: str = PAPER_MODE) -> str:
    """The key of an ensemble configuration: the strategy, then the mode's suffix (none for the paper's)."""
    return f"{strategy}{suffix(mode)}"


def configuration_label(key: str) -> str:
    """``multiple_joint`` -> ``multiple, joint``: a configuration key as tables and legends print it."""
    for mode in MODES:
        if suffix(mode) and key.endswith(suffix(mode)):
            return f"{key[:-len(suffix(mode))]}, {mode}"
    return key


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
    if name == "nominal":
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


def alpha_label(alpha: float) -> str:
    """The canonical text of an alpha in file names and tables: ``0.06``, ``0.1``."""
    return repr(float(alpha))
