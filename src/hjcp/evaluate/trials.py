"""The trials of a comparison: ``n`` initial states drawn from one named random stream.

Every controller of a comparison runs on the same trials, so a stage that
needs the evaluation's initial states again (the subsets, the known answer)
names the same ``TrialSet`` rather than re-deriving the stream's name and keys.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class TrialSet:
    """``n`` initial states of ``stream`` keyed by ``keys`` (``hjcp.core.seeding.stream(stream, *keys)``)."""

    stream: str
    n: int
    keys: tuple[int, ...]

    @classmethod
    def evaluation(cls, seed: int, n: int) -> "TrialSet":
        """The workflow's evaluation trials (every table's cells)."""
        return cls("evaluation", int(n), (int(seed),))

    @classmethod
    def selection(cls, seed: int, n: int) -> "TrialSet":
        """Trials disjoint from the evaluation's, on which Table 2 chooses its best member."""
        return cls("selection", int(n), (int(seed),))

    @classmethod
    def primary(cls, seed: int, n: int) -> "TrialSet":
        """The primary comparison's fresh paired trials (``hjcp.evaluate.primary``), keyed by their number too:
        a plan of another size draws other trials, never these as its prefix (no optional stopping)."""
        return cls("primary", int(n), (int(seed), int(n)))

    @classmethod
    def certification(cls, seed: int, n: int) -> "TrialSet":
        """Phase 2's fresh trials: a stream of their own for each N_cert."""
        return cls("certification", int(n), (int(seed), int(n)))

    def initial_states(self, env, device="cpu"):
        from hjcp.core.seeding import stream

        return env.sample_initial(self.n, generator=stream(self.stream, *self.keys, device=device))
