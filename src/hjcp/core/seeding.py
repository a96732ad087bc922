"""Named random streams: every source of randomness is a generator derived from the config's seeds.

A stream is a name (``"train"``, ``"calibration"``, ``"evaluation"``, ...) and
integer keys (a member's seed, an alpha in millionths, ...), whose entropy is
``[crc32(name), *keys]`` for numpy's ``SeedSequence``. Two streams share a seed
only if their entropies are equal, and ``SeedSequence`` drops trailing zero
words, so a name must always take the same number of keys (``(x, 5)`` and
``(x, 5, 0)`` would be one stream). ``tests/pipeline/test_streams.py`` checks
both over every stream a workflow run draws: with ``HJCP_STREAM_LOG`` set to a
file, each stream drawn appends its name and keys there.

Torch is imported only where a torch generator is made, so that the Snakefile's
numpy streams (the draws) cost no torch import.
"""

from __future__ import annotations

import os
import zlib

import numpy as np

STREAM_LOG = "HJCP_STREAM_LOG"  # an environment variable: the file that records every stream drawn


def stream_entropy(name: str, *keys: int) -> list[int]:
    """The ``SeedSequence`` entropy of the stream ``name`` with integer ``keys``; recorded where
    ``HJCP_STREAM_LOG`` names a file."""
    for k in keys:
        if int(k) != k or k < 0:
            raise ValueError(f"stream keys must be non-negative integers, got {keys!r}")
    keys = tuple(int(k) for k in keys)
    log = os.environ.get(STREAM_LOG)
    if log:
        with open(log, "a") as handle:
            handle.write("\t".join([name, *map(str, keys)]) + "\n")
    return [zlib.crc32(name.encode()), *keys]


def stream_seed(name: str, *keys: int) -> int:
    """A 63-bit seed for the stream ``name`` with integer ``keys`` (for example a member seed)."""
    state = np.random.SeedSequence(stream_entropy(name, *keys)).generate_state(2, np.uint32)
    return int(state.view(np.uint64)[0] >> 1)


def stream(name: str, *keys: int, device="cpu"):
    """A fresh ``torch.Generator`` for the stream ``name`` with ``keys``, on ``device``."""
    import torch

    return torch.Generator(device=device).manual_seed(stream_seed(name, *keys))


def numpy_stream(name: str, *keys: int) -> np.random.Generator:
    """A numpy ``Generator`` for the stream ``name`` with ``keys``, from the same entropy as ``stream``'s."""
    return np.random.default_rng(np.random.SeedSequence(stream_entropy(name, *keys)))
