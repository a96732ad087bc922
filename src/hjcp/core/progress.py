"""Progress of a long job, in one form for all of them: plain lines in a log, a tqdm bar on a terminal.

A job run by Snakemake writes to its log file, where a bar's carriage returns would be noise, so there it
gets one line per report: the count done, the rate, the time so far and the time left. Run by hand in a
terminal, the same job draws a tqdm bar instead.
"""

from __future__ import annotations

import sys
import time
from typing import Callable, TextIO

# Seconds between two plain progress lines of one job.
PROGRESS_EVERY_S = 10.0


def on_terminal(stream: TextIO | None = None) -> bool:
    stream = sys.stderr if stream is None else stream
    return bool(getattr(stream, "isatty", lambda: False)())


def eta_text(done: float, total: float, elapsed_s: float) -> str:
    """``"12 s so far, 36 s to go"`` at a steady rate; nothing to go once done."""
    if done <= 0:
        return f"{elapsed_s:.0f} s so far"
    left = elapsed_s * (total - done) / done
    return f"{elapsed_s:.0f} s so far" + (f", {left:.0f} s to go" if done < total else "")


def progress_text(what: str, done: int, total: int, unit: str, elapsed_s: float, note: str = "") -> str:
    """One plain progress line: ``"evaluate member1: 3/13 cells (23%)  0.8 cells/s  4 s so far, 13 s to go"``."""
    rate = done / elapsed_s if elapsed_s > 0 else 0.0
    rate_text = f"{rate:.1f}" if rate < 10 else f"{rate:.0f}"
    line = (f"{what}: {done}/{total} {unit} ({100 * done / max(total, 1):.0f}%)  {rate_text} {unit}/s  "
            f"{eta_text(done, total, elapsed_s)}")
    return line + (f"  {note}" if note else "")


def terminal_bar(total: int, what: str, unit: str):
    """The tqdm bar that every job draws on a terminal: on stderr, gone once the job ends."""
    from tqdm import tqdm

    return tqdm(total=total, desc=what, unit=f" {unit}", file=sys.stderr, leave=False)


class Progress:
    """``total`` units of work, reported as they are done.

    ``advance(n, note)`` marks ``n`` more done. Off a terminal a line goes to ``log`` at the first unit, then
    at most every ``every_s`` seconds, and at the last; on a terminal (``bar=None`` asks stderr) a tqdm bar
    takes their place.
    """

    def __init__(self, total: int, what: str, unit: str, *, log: Callable[[str], None] | None = None,
                 every_s: float = PROGRESS_EVERY_S, bar: bool | None = None, clock=time.perf_counter):
        self.total, self.what, self.unit, self.every_s, self.clock = int(total), what, unit, every_s, clock
        self.log = log or (lambda line: print(line, file=sys.stderr, flush=True))
        self.done, self.start, self.last_line = 0, clock(), None
        self.bar = terminal_bar(self.total, what, unit) if (on_terminal() if bar is None else bar) else None

    def advance(self, n: int = 1, note: str = "") -> None:
        self.done += n
        if self.bar is not None:
            self.bar.update(n)
            if note:
                self.bar.set_postfix_str(note)
            return
        now = self.clock()
        if self.last_line is None or now - self.last_line >= self.every_s or self.done >= self.total:
            self.log(progress_text(self.what, self.done, self.total, self.unit, now - self.start, note))
            self.last_line = now

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
