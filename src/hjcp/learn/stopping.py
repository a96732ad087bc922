"""When training stops: at a quality target held over consecutive validations, at a plateau, or at the budget.

The rule sees only the validations' quality figures, in order, so it is as
deterministic as they are: the same seed, config and machine stop at the same
update. A member that stops at a plateau or at the budget without reaching the
target says so (``StopRule.outcome``): the checkpoint records the reason and
the best quality seen, and the training log prints both.
"""

from __future__ import annotations

from dataclasses import dataclass, field

REACHED = "quality"  # the target held at `patience` consecutive validations
PLATEAU = "plateau"  # the best quality did not rise for `plateau` validations
BUDGET = "budget"  # total_updates ran out first (or no target was set)


@dataclass
class StopRule:
    """Stop once ``quality >= target`` at ``patience`` consecutive validations, or once the best quality, if
    positive, has not risen at ``plateau`` consecutive validations (None: never), and otherwise at the budget.

    ``target`` None disables both early stops: training runs to ``total_updates``, as before the rule.
    """

    target: float | None = None
    patience: int = 2
    plateau: int | None = None
    qualities: list[float] = field(default_factory=list)
    updates: list[int] = field(default_factory=list)
    reason: str | None = None

    def __post_init__(self):
        if self.patience < 1:
            raise ValueError(f"train.stop_patience must be at least 1, got {self.patience}")
        if self.plateau is not None and self.plateau < 1:
            raise ValueError(f"train.stop_plateau must be at least 1 or null, got {self.plateau}")

    def observe(self, quality: float, update: int) -> bool:
        """Record one validation; True when training should stop after it."""
        self.qualities.append(float(quality))
        self.updates.append(int(update))
        if self.target is None:
            return False
        recent = self.qualities[-self.patience:]
        if len(recent) == self.patience and min(recent) >= self.target:
            self.reason = REACHED
            return True
        # A plateau needs a quality to stand on: while no validation has found an alpha within the violation
        # bound (quality 0), the member is still learning to be safe, not levelling off.
        if self.plateau is not None and len(self.qualities) > self.plateau:
            before = max(self.qualities[: -self.plateau])
            if before > 0 and max(self.qualities[-self.plateau:]) <= before:
                self.reason = PLATEAU
                return True
        return False

    def outcome(self, stopped_update: int) -> dict:
        """What the checkpoint records: why and where training stopped, the target, and the best quality seen."""
        return {
            "reason": self.reason or BUDGET,
            "stopped_update": int(stopped_update),
            "target": self.target,
            "reached": self.reason == REACHED,
            "best_quality": max(self.qualities) if self.qualities else None,
            "validations": len(self.qualities),
        }

    @staticmethod
    def describe(outcome: dict) -> str:
        """One log line for ``outcome``; a member short of its target is named as such."""
        where = f"stopped at update {outcome['stopped_update']} after {outcome['validations']} validations"
        best = outcome["best_quality"]
        best_text = "no validation" if best is None else f"best quality {best:.3f}"
        if outcome["target"] is None:
            return f"{where} (no quality target; {best_text})"
        if outcome["reached"]:
            return f"{where}: quality target {outcome['target']:g} reached ({best_text})"
        cause = "the quality stopped rising" if outcome["reason"] == PLATEAU else "the update budget ran out"
        return f"{where}: BELOW its quality target {outcome['target']:g}, {cause} ({best_text})"
