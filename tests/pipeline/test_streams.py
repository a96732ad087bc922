"""No two random streams of a workflow run share a seed: every (stream name, keys) that the smoke run's jobs draw
(all, deployment and draws, every kind of job) is recorded (hjcp.core.seeding's HJCP_STREAM_LOG) and checked.

numpy's SeedSequence drops trailing zero words, so (x, 5) and (x, 5, 0) would be one stream: a name must always
take the same number of keys, and then distinct keys are distinct seeds. The same code draws the same names with
the same number of keys under any config (config.yaml's keys differ in their values only), so what holds here
holds for a full run.
"""

from collections import defaultdict

import numpy as np
import pytest

from hjcp.core.seeding import stream_entropy


def recorded(smoke_run) -> set[tuple[str, tuple[int, ...]]]:
    streams = set()
    for line in (smoke_run / "streams.log").read_text().splitlines():
        name, *keys = line.split("\t")
        streams.add((name, tuple(int(k) for k in keys)))
    return streams


def state(name, keys) -> tuple[int, ...]:
    return tuple(np.random.SeedSequence(stream_entropy(name, *keys)).generate_state(8))


def test_every_stream_the_workflow_draws_has_a_seed_of_its_own(smoke_run):
    streams = recorded(smoke_run)
    names = {name for name, _ in streams}
    # the run drew training, calibration, evaluation, certification, closed-loop, draws and figure streams
    assert {"train", "init", "calibration", "evaluation", "selection", "certification", "figure", "draws",
            "risk-certification"} <= names and len(streams) > 100
    counts = defaultdict(set)
    for name, keys in streams:
        counts[name].add(len(keys))
    assert {name: n for name, n in counts.items() if len(n) > 1} == {}  # one number of keys per name
    crcs = defaultdict(set)
    for name in names:
        crcs[stream_entropy(name)[0]].add(name)
    assert [sorted(n) for n in crcs.values() if len(n) > 1] == []
    seeds = defaultdict(set)
    for name, keys in streams:
        seeds[state(name, keys)].add((name, keys))
    assert [sorted(s) for s in seeds.values() if len(s) > 1] == []


def test_a_trailing_zero_key_is_the_same_stream_which_is_why_a_name_keeps_its_number_of_keys():
    assert state("calibration", (5,)) == state("calibration", (5, 0)) != state("calibration", (5, 1))
    with pytest.raises(ValueError, match="non-negative integers"):
        stream_entropy("calibration", -1)
