"""Named random streams: every source of randomness is a generator derived from the config's seeds.

Streams with different names (``"train"``, ``"calibration"``, ``"evaluation"``,
...) or keys never share a seed, so their samples never coincide by
construction.
"""

from __future__ import annotations

import zlib

import numpy as np
import torch


def stream_seed(name: str, *keys: int) -> int:
    """A 63-bit seed for the stream ``name`` with integer ``keys`` (for example a member seed)."""
    for k in keys:
        if int(k) != k or k < 0:
            raise ValueError(f"stream keys must be non-negative integers, got {keys!r}")
    entropy = [zlib.crc32(name.encode()), *map(int, keys)]
    return int(np.random.SeedSequence(entropy).generate_state(2, np.uint32).view(np.uint64)[0] >> 1)


def stream(name: str, *keys: int, device: str | torch.device = "cpu") -> torch.Generator:
    """A fresh ``torch.Generator`` for the stream ``name`` with ``keys``, on ``device``."""
    return torch.Generator(device=device).manual_seed(stream_seed(name, *keys))
