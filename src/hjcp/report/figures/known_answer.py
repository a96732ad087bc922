"""A known-answer system's figure: each member's learned safe set against the true one."""

from __future__ import annotations

from collections.abc import Mapping

import matplotlib.ticker
import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from hjcp.report.figures.base import SUCCESS, VIOLATION, plt


def safe_sets(p: np.ndarray, v: np.ndarray, truth: np.ndarray, grid_value: np.ndarray,
              members: Mapping[int, tuple[np.ndarray, float, float]], alpha: float):
    """A known-answer system's safe sets over its ``(p, v)`` box, one panel per member.

    ``truth``, ``grid_value`` and each member's value are indexed ``[p, v]``; ``members`` maps a seed to its
    value, its q_hat at ``alpha`` and its IoU with the true safe set. Each panel shades the true safe set and
    draws the zero levels of the grid value, of the member's V and of its calibrated bound ``V - q_hat``.
    """
    fig, axes = plt.subplots(1, len(members), figsize=(3.1 * len(members) + 0.4, 3.2), sharey=True, squeeze=False)
    for ax, (seed, (value, q_hat, iou)) in zip(axes[0], members.items()):
        ax.contourf(p, v, truth.T.astype(float), levels=[0.5, 1.5], colors=["0.87"])
        ax.contour(p, v, truth.T.astype(float), levels=[0.5], colors="k", linewidths=1.3)
        ax.contour(p, v, grid_value.T, levels=[0.0], colors="0.35", linestyles="--", linewidths=1.0)
        # V = 0 drawn wide under the bound's thinner line, so that both show where q_hat is small
        ax.contour(p, v, value.T, levels=[0.0], colors=VIOLATION, linewidths=2.6)
        ax.contour(p, v, (value - q_hat).T, levels=[0.0], colors=SUCCESS, linewidths=1.1)
        ax.set_title(f"member {seed}: IoU {iou:.3f}, q̂ = {q_hat:.3f}", fontsize=9)
        ax.set_xlabel("position p")
        ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(5))
    axes[0][0].set_ylabel("speed v")
    handles = [Patch(color="0.87", label="true safe set"), Line2D([], [], color="k", label="its boundary"),
               Line2D([], [], color="0.35", ls="--", label="grid value = 0"),
               Line2D([], [], color=VIOLATION, lw=2.6, label=r"$V_\theta = 0$"),
               Line2D([], [], color=SUCCESS, label=rf"$V_\theta - \hat q({alpha:g}) = 0$")]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=7, frameon=False,
               bbox_to_anchor=(0.5, -0.04))
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    return fig

