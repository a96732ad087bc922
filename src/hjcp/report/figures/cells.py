"""The figures drawn from the summary of evaluation cells (``hjcp.evaluate.cells.summarize``): Fig. 2, each
member's alpha curve and Fig. 3a, each called with the summary and its registry entry's arguments."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from hjcp.report.figures.base import SUCCESS, VIOLATION, plt, yerr


def robustness(summary: pd.DataFrame, controllers: Sequence[str], titles: Sequence[str]):
    """Fig. 2: violation and success bars across alpha for the ensemble and each member."""
    fig, axes = plt.subplots(1, len(controllers), figsize=(2.6 * len(controllers), 3.0), sharey=True)
    axes = np.atleast_1d(axes)
    for ax, controller, title in zip(axes, controllers, titles):
        cells = summary[summary.controller == controller].sort_values("alpha")
        x = np.arange(len(cells))
        for offset, metric, color in ((-0.2, "violation", VIOLATION), (0.2, "success", SUCCESS)):
            ax.bar(x + offset, cells[f"{metric}_rate"], width=0.4, color=color, label=metric,
                   yerr=yerr(cells, metric), capsize=2, error_kw={"lw": 0.8})
        ax.set_xticks(x, [f"{a:g}" for a in cells.alpha], rotation=60)
        ax.set_xlabel(r"$\alpha$")
        ax.set_title(title)
        ax.set_ylim(0, 1.05)
    axes[0].set_ylabel(f"rate over {int(summary.trials.max())} trials")
    axes[0].legend(loc="center left", fontsize=7)
    fig.suptitle("Violation and success rates of the ensemble (Algorithm 2) and each member (Algorithm 1); "
                 "bars show 95% Wilson intervals", fontsize=9)
    fig.tight_layout()
    return fig



def alpha_curves(summary: pd.DataFrame, controllers: Sequence[str], titles: Sequence[str],
                 max_violation: float):
    """Each member's violation and success against alpha (log scale), the violation bar, and the alpha of
    highest success among those within it (``hjcp.evaluate.quality.choose_alpha``, here on the plotted trials)."""
    from hjcp.evaluate.quality import choose_alpha

    fig, axes = plt.subplots(1, len(controllers), figsize=(2.8 * len(controllers), 3.0), sharey=True)
    axes = np.atleast_1d(axes)
    for ax, controller, title in zip(axes, controllers, titles):
        cells = summary[summary.controller == controller].sort_values("alpha")
        for metric, color in (("violation", VIOLATION), ("success", SUCCESS)):
            ax.errorbar(cells.alpha, cells[f"{metric}_rate"], yerr=yerr(cells, metric), marker=".", capsize=2,
                        color=color, label=metric, lw=1)
        ax.axhline(max_violation, color=VIOLATION, ls="--", lw=0.8)
        chosen = choose_alpha(cells.rename(columns={"violation_rate": "violation", "success_rate": "success"}),
                              max_violation)
        if chosen is not None:
            ax.axvline(chosen, color="0.4", ls=":", lw=1)
            ax.set_title(f"{title}\nchosen alpha {chosen:g}", fontsize=8)
        else:
            ax.set_title(f"{title}\nno alpha within the bar", fontsize=8)
        ax.set_xscale("log")
        ax.set_xlabel(r"$\alpha$")
        ax.set_ylim(0, 1.05)
    axes[0].set_ylabel(f"rate over {int(summary.trials.max())} trials")
    axes[0].legend(loc="center left", fontsize=7)
    fig.suptitle(f"Algorithm 1 across alpha, 95% Wilson intervals; dashed: violation {max_violation:g}",
                 fontsize=9)
    fig.tight_layout()
    return fig



# The paper's caption: the radar's rings step by 0.2 for success and by 0.04 for violation.
RADAR_RING_STEP = {"success": 0.2, "violation": 0.04}
RADAR_LABELS = 5  # rings labelled at most: more labels overlap near the centre, where the rings crowd


def ring_labels(rings: Sequence[float], most: int = RADAR_LABELS) -> list[str]:
    """The radar's ring labels: the outermost ring and every k-th inside it, so that at most ``most`` are
    labelled; the others are drawn unlabelled."""
    every = max(1, int(np.ceil(len(rings) / most)))
    return [f"{r:.2f}" if (len(rings) - 1 - i) % every == 0 else "" for i, r in enumerate(rings)]



def strategies(summary: pd.DataFrame, controllers: Mapping[str, str]):
    """Fig. 3a: the ensemble's strategies against each other across alpha, as line plots with intervals and
    as the paper's radar. ``controllers`` maps a strategy's name to its controller in ``summary``."""
    fig = plt.figure(figsize=(9, 7))
    frames = {name: summary[summary.controller == c].sort_values("alpha") for name, c in controllers.items()}
    for col, metric in enumerate(("success", "violation")):
        ax = fig.add_subplot(2, 2, col + 1)
        for name, cells in frames.items():
            ax.errorbar(cells.alpha, cells[f"{metric}_rate"], yerr=yerr(cells, metric), marker="o",
                        capsize=3, label=name)
        ax.set_xlabel(r"$\alpha$")
        ax.set_ylabel(f"{metric} rate")
        ax.set_title(f"{metric.capitalize()} rate, 95% Wilson intervals")
        ax.set_ylim(bottom=0)
        ax.legend()
        radar = fig.add_subplot(2, 2, col + 3, projection="polar")
        # One spoke per alpha of any configuration; one evaluated at fewer alphas (a mode calibrated by rollouts,
        # evaluation.rollout_every_alpha) shows at its own spokes, its polygon closed only over every spoke.
        alphas = np.array(sorted(set().union(*(set(f.alpha) for f in frames.values()))))
        angles = np.linspace(0, 2 * np.pi, len(alphas), endpoint=False)
        for name, cells in frames.items():
            at = angles[np.searchsorted(alphas, cells.alpha.to_numpy())]
            r = cells[f"{metric}_rate"].to_numpy()
            if len(at) == len(alphas):
                at, r = np.append(at, at[0]), np.append(r, r[0])
            radar.plot(at, r, marker="o", label=name)
        step = RADAR_RING_STEP[metric]
        largest = float(max(f[f"{metric}_rate"].max() for f in frames.values()))
        top = min(step * max(np.ceil(largest / step - 1e-9), 1), 1.0)
        radar.set_ylim(0, top)  # the centre is 0, as in the paper
        rings = np.arange(step, top + step / 2, step)
        radar.set_yticks(rings)
        radar.set_yticklabels(ring_labels(rings), fontsize=7)
        radar.set_rlabel_position(90 / len(alphas))  # the ring labels sit between two alpha spokes
        radar.set_xticks(angles, [f"α={a:g}" for a in alphas], fontsize=7)
        radar.set_title(f"{metric.capitalize()} (radar, as in the paper)", fontsize=9)
    fig.suptitle("The ensemble under each switching strategy and calibration mode", fontsize=10)
    fig.tight_layout()
    return fig
