"""The highway scene as Fig. 4 draws it: the road and its shoulders, the goal line, the other two vehicles and
the ego, and the paths so far. ``hjcp.report.figures.scene.environment`` draws its panels with ``draw_scene``, and the
gymnasium view's ``render()`` returns ``scene_image`` of the current episode, so both show one geometry."""

from __future__ import annotations

import numpy as np

from hjcp.systems.highway.dynamics import X_E, X_F, X_L, Y_E, Y_F, Y_L


def draw_scene(ax, x0: np.ndarray, states: np.ndarray, road=(0.0, 2.0), goal_y: float = 20.0) -> None:
    """Onto ``ax``: the shoulders, the goal line, each other vehicle's path with its start (filled) and its
    position at the last state (hollow), and the ego at ``x0`` with its path; ``states`` is ``(T+1, 10)``."""
    from matplotlib.patches import Circle, Rectangle

    end = states[-1]
    ax.axvspan(road[0] - 0.6, road[0], color="0.85")
    ax.axvspan(road[1], road[1] + 0.6, color="0.85")
    ax.axhline(goal_y, color="green", ls=":", lw=1)
    ax.text(road[0] + 0.05, goal_y + 0.3, f"goal y = {goal_y:g}", color="green", fontsize=7)
    for xi, yi, color, name in ((X_F, Y_F, "tab:red", "front"), (X_L, Y_L, "tab:purple", "lateral")):
        ax.plot(states[:, xi], states[:, yi], color=color, lw=1, ls="--")
        ax.add_patch(Circle((x0[xi], x0[yi]), 0.25, color=color, alpha=0.6, label=f"{name} vehicle at t=0"))
        ax.add_patch(Circle((end[xi], end[yi]), 0.25, fill=False, ec=color, lw=1.2))
    ax.add_patch(Rectangle((x0[X_E] - 0.15, x0[Y_E] - 0.25), 0.3, 0.5, color="tab:blue", alpha=0.6,
                           label="ego at t=0"))
    ax.plot(states[:, X_E], states[:, Y_E], color="tab:blue", lw=1.5, label="ego path")


def frame_scene(ax, states: np.ndarray, road=(0.0, 2.0)) -> None:
    """Fig. 4's view: the road and its shoulders across, y from below every vehicle to past the goal."""
    ax.set_xlim(road[0] - 0.6, road[1] + 0.6)
    ax.set_ylim(min(0.0, states[:, [Y_E, Y_F, Y_L]].min()) - 0.5, 22)
    ax.set_aspect("equal")


def scene_image(states: np.ndarray, road=(0.0, 2.0), goal_y: float = 20.0, title: str = "",
                size=(240, 520)) -> np.ndarray:
    """The scene of one episode so far (``states``: ``(t+1, 10)``, the first row its start) as an RGB image of
    ``size`` (width, height) pixels, ``uint8`` of shape ``(height, width, 3)``; the ego now is a star."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    states = np.asarray(states, dtype=float).reshape(-1, states.shape[-1])
    dpi = 80
    fig = Figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0.12, 0.06, 0.84, 0.88))
    draw_scene(ax, states[0], states, road, goal_y)
    ax.plot([states[-1, X_E]], [states[-1, Y_E]], marker="*", color="tab:blue", ms=11, ls="none")
    frame_scene(ax, states, road)
    ax.set_title(title, fontsize=7)
    ax.tick_params(labelsize=6)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()
