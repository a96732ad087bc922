"""The highway's scenes: Fig. 4 (the road, the vehicles and the ego's paths) and the value slice."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from matplotlib.lines import Line2D

from hjcp.core.protocols import NOMINAL
from hjcp.report.figures.base import plt


def environment(x0: np.ndarray, runs: Mapping[str, tuple[np.ndarray, np.ndarray, int]], road=(0.0, 2.0),
                goal_y: float = 20.0):
    """Fig. 4: the road, the vehicles at x0 (filled) and where each run ended (hollow), the ego's path
    under each controller, the steps on pi_safe and the switch points.

    ``runs`` maps a title to ``(states (T+1, 10), sources (T,), steps)``.
    """
    # Here, not at the top: hjcp.systems.highway imports torch, which the other figures' jobs do not need.
    from hjcp.systems.highway import X_E, Y_E
    from hjcp.systems.highway.scene import draw_scene, frame_scene

    fig, axes = plt.subplots(1, len(runs), figsize=(3.6 * len(runs), 8.2), sharey=True)
    axes = np.atleast_1d(axes)
    for ax, (title, (states, sources, steps)) in zip(axes, runs.items()):
        states = states[: steps + 1]
        end = states[-1]
        draw_scene(ax, x0, states, road, goal_y)
        safe = sources[:steps] != NOMINAL
        ax.scatter(states[:-1][safe, X_E], states[:-1][safe, Y_E], s=8, color="black", zorder=3,
                   label="pi_safe acts")
        switches = np.flatnonzero(np.diff(sources[:steps]) != 0) + 1
        ax.scatter(states[switches, X_E], states[switches, Y_E], marker="x", s=40, color="tab:red", zorder=4,
                   label="switch")
        ax.plot([end[X_E]], [end[Y_E]], marker="*", color="tab:blue", ms=11, ls="none",
                label="ego at the end (hollow: others)")
        ax.set_title(title, fontsize=8)
        frame_scene(ax, states, road)
        ax.set_xlabel("x")
    axes[0].set_ylabel("y")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=7, frameon=False)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    return fig



def value_slice(data, road=(0.0, 2.0), goal_y: float = 20.0):
    """One row per member: V, V - q_hat (pi_nom is released where it is > 0) and the rollout V* of its pi_safe
    over the ego's position in one scene (``hjcp.evaluate.value_slice.ValueSlice``). Each panel's own zero
    level is solid; V* = 0, the boundary of the set from which pi_safe stays safe, is dashed on every panel.
    The other two vehicles are drawn where the scene holds them."""
    from hjcp.systems.highway import X_F, X_L, Y_F, Y_L

    panels = (("value", "V"), ("released", "V - q_hat"), ("rollout", "V* (rollout of pi_safe)"))
    rows = len(data.seeds)
    fig, axes = plt.subplots(rows, 3, figsize=(8.4, 3.4 * rows), sharex=True, sharey=True, squeeze=False)
    extent = (data.x[0], data.x[-1], data.y[0], data.y[-1])
    for i, seed in enumerate(data.seeds):
        for j, (field, title) in enumerate(panels):
            ax = axes[i, j]
            grid = getattr(data, field)[i]
            scale = float(np.nanmax(np.abs(grid))) or 1.0
            image = ax.imshow(grid, origin="lower", extent=extent, cmap="RdBu", vmin=-scale, vmax=scale,
                              aspect="auto")
            ax.grid(False)
            ax.contour(data.x, data.y, grid, levels=[0.0], colors="k", linewidths=1.2)
            ax.contour(data.x, data.y, data.rollout[i], levels=[0.0], colors="k", linewidths=1.0,
                       linestyles="--")
            for xi, yi, color in ((X_F, Y_F, "tab:red"), (X_L, Y_L, "tab:purple")):
                ax.plot([data.scene[xi]], [data.scene[yi]], marker="o", ms=8, color=color, ls="none")
            label = f"member {seed}: {title}" + (f", q_hat = {data.q_hat[i]:.2f}" if field == "released" else "")
            ax.set_title(label, fontsize=8)
            fig.colorbar(image, ax=ax, fraction=0.05)
        axes[i, 0].set_ylabel("ego y")
    for ax in axes[-1]:
        ax.set_xlabel("ego x")
    handles = [Line2D([], [], color="k", lw=1.2, label="zero level of the panel"),
               Line2D([], [], color="k", lw=1.0, ls="--", label="V* = 0: the boundary of pi_safe's safe set"),
               Line2D([], [], color="tab:red", marker="o", ls="none", label="front vehicle"),
               Line2D([], [], color="tab:purple", marker="o", ls="none", label="lateral vehicle")]
    fig.legend(handles=handles, loc="lower center", ncol=2, fontsize=7, frameon=False)
    fig.suptitle("The learned values over the ego's position, the other vehicles and the ego's speed and heading "
                 "held (Fig. 4's scene)", fontsize=9)
    fig.tight_layout(rect=(0, 0.04, 1, 0.98))
    return fig

