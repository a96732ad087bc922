"""Progress of long jobs (hjcp.core.progress): the plain lines' text by hand, and when they are written."""

from hjcp.core.progress import Progress, eta_text, progress_text


class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def test_a_progress_line_by_hand():
    assert progress_text("evaluate member1", 3, 12, "cells", 6.0, "alpha 0.06: 1 of 40 trials violated") == (
        "evaluate member1: 3/12 cells (25%)  0.5 cells/s  6 s so far, 18 s to go  alpha 0.06: 1 of 40 trials violated")
    assert eta_text(12, 12, 24.0) == "24 s so far"  # nothing left to go once done
    assert eta_text(0, 12, 2.0) == "2 s so far"  # no rate yet, so no estimate


def test_lines_come_at_the_first_unit_then_every_period_and_at_the_last():
    clock, lines = Clock(), []
    progress = Progress(10, "job", "units", log=lines.append, every_s=5.0, bar=False, clock=clock)
    for _ in range(10):
        clock.now += 2.0
        progress.advance()
    # units done at t = 2, 4, ..., 20 s: a line at the first (2 s), then once 5 s have passed since the last
    # line (8 s, 14 s), and at the last (20 s)
    assert [line.split(":")[1].split()[0] for line in lines] == ["1/10", "4/10", "7/10", "10/10"]
    assert lines[-1] == "job: 10/10 units (100%)  0.5 units/s  20 s so far"


def test_with_no_period_every_unit_gets_its_line():
    lines = []
    progress = Progress(3, "calibrate member 1", "phases", log=lines.append, every_s=0, bar=False, clock=Clock())
    for note in ("a", "b", "c"):
        progress.advance(note=note)
    assert [line.rsplit("  ", 1)[1] for line in lines] == ["a", "b", "c"]


def test_on_a_terminal_a_bar_takes_the_place_of_the_lines(capsys):
    lines = []
    with Progress(4, "evaluate member1", "cells", log=lines.append, bar=True) as progress:
        for _ in range(4):
            progress.advance(note="alpha 0.1")
    assert lines == [] and progress.bar.n == 4
    assert "evaluate member1" in capsys.readouterr().err


def test_a_fast_rate_is_a_whole_number():
    line = progress_text("train", 2500, 10000, "updates", 20.0)
    assert line.startswith("train: 2500/10000 updates (25%)  125 updates/s")
