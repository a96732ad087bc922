"""Drawing states: uniform boxes and mixtures of two start distributions, on a generator's device.

The systems and the learner share these; they live apart from the registry
(``hjcp.systems``), which names the systems and so must not be imported by them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import torch


def uniform_box(low, high, n: int, generator: torch.Generator, dtype=None) -> torch.Tensor:
    """``n`` states drawn uniformly from the box ``[low, high]``, on the generator's device (float32 by default).

    The generator is required: every random stream in hjcp is explicit.
    """
    import torch

    if not isinstance(generator, torch.Generator):
        raise TypeError("sampling states needs a torch.Generator (generator=...)")
    if int(n) != n or n < 0:
        raise ValueError(f"n must be a non-negative integer, got {n!r}")
    dtype = torch.float32 if dtype is None else dtype
    device = generator.device
    lo = torch.tensor(low, dtype=dtype, device=device)
    hi = torch.tensor(high, dtype=dtype, device=device)
    return lo + (hi - lo) * torch.rand((int(n), len(lo)), generator=generator, dtype=dtype, device=device)


def mixed_starts(paper: "torch.Tensor", other: "torch.Tensor", share: float,
                 generator: "torch.Generator") -> "torch.Tensor":
    """Row by row, ``other`` with probability ``share`` and ``paper`` otherwise (one uniform draw a row): how
    training and the gym views mix a system's extra reset box into the trial box."""
    import torch

    use_other = torch.rand(paper.shape[0], generator=generator, device=generator.device) < share
    return torch.where(use_other[:, None], other, paper)
