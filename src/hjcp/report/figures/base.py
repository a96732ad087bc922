"""What every figure shares: matplotlib off-screen, the seaborn theme, the two rate colours, and ``save``."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import seaborn as sns  # noqa: E402

from hjcp.core.files import atomic_write  # noqa: E402

VIOLATION, SUCCESS = "tab:blue", "tab:orange"

sns.set_theme(style="whitegrid", context="paper")


def save(fig, stem: str | os.PathLike) -> None:
    """``stem.pdf`` and ``stem.png``, each written atomically; closes the figure."""
    stem = Path(stem)
    for ext in ("pdf", "png"):
        atomic_write(stem.with_suffix(f".{ext}"),
                     lambda tmp, ext=ext: fig.savefig(tmp, format=ext, dpi=150, bbox_inches="tight",
                                                      metadata={"CreationDate": None} if ext == "pdf" else None))
    plt.close(fig)


def yerr(frame: pd.DataFrame, metric: str) -> np.ndarray:
    """The error bars of a rate from its Wilson interval's columns (``<metric>_rate``, ``_low``, ``_high``)."""
    rate = frame[f"{metric}_rate"].to_numpy()
    return np.vstack([rate - frame[f"{metric}_low"].to_numpy(), frame[f"{metric}_high"].to_numpy() - rate])
