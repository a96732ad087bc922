"""One member's figures: its training log and its calibration scores."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd
import seaborn as sns

from hjcp.report.figures.base import SUCCESS, VIOLATION, plt


def training_curves(history: pd.DataFrame, selected_update: int, seed: int, stop: dict | None = None):
    """The training log of member ``seed``; ``stop`` (the checkpoint's ``training_stop``) titles it with why
    training stopped, and says so plainly when the member stopped short of its quality target."""
    fig, axes = plt.subplots(1, 5, figsize=(16, 2.8))
    for ax, column, title in zip(axes[:3], ("critic_loss", "actor_loss", "probe_value"),
                                 ("critic loss", "actor loss", "mean V on the probe states")):
        ax.plot(history["update"], history[column])
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("update")
        ax.axvline(selected_update, color="k", ls=":", lw=1)
    val = history.dropna(subset=["val_violation"])
    curve = "val_quality" in val  # validation.rule: curve (hjcp.pipeline.train_member.SELECTORS); else success at q_hat
    success, title = ((val.val_quality, "validation: quality on the alpha curve") if curve
                      else (val.val_success, "held-out validation filter"))
    axes[3].plot(val["update"], val.val_violation, marker=".", color=VIOLATION, label="violation")
    axes[3].plot(val["update"], success, marker=".", color=SUCCESS, label="success")
    axes[3].axvline(selected_update, color="k", ls=":", lw=1, label=f"chosen ({selected_update})")
    axes[3].set_title(title, fontsize=9)
    axes[3].set_xlabel("update")
    axes[3].set_ylim(0, 1)
    axes[3].legend(fontsize=7)
    axes[4].plot(val["update"], val.val_alpha if curve else val.val_q, marker=".", color="0.3")
    axes[4].axvline(selected_update, color="k", ls=":", lw=1)
    axes[4].set_title("alpha of that success" if curve else "switching threshold q of the validation filter",
                      fontsize=9)
    if curve and (val.val_alpha > 0).any():  # NaN where no alpha kept violation within the bound
        axes[4].set_yscale("log")
    axes[4].set_xlabel("update")
    title = f"Training of member {seed}"
    if stop is not None and stop.get("target") is not None:
        title += (f": quality target {stop['target']:g} reached, stopped at update {stop['stopped_update']}"
                  if stop["reached"] else f": BELOW its quality target {stop['target']:g} (best "
                  f"{stop['best_quality'] or 0:.3f}), stopped at update {stop['stopped_update']} ({stop['reason']})")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig



def score_histogram(scores: np.ndarray, quantiles: Mapping[str, float], seed: int):
    fig, ax = plt.subplots(figsize=(6.5, 3.5))
    positive = scores[scores > 0]
    ax.hist(positive, bins=60, color="0.6")
    ax.set_yscale("log")
    palette = sns.color_palette("rocket", len(quantiles))
    for color, (alpha, q) in zip(palette, sorted(quantiles.items(), key=lambda kv: float(kv[0]))):
        if np.isfinite(q):
            ax.axvline(q, color=color, lw=1.2, label=f"q̂({alpha}) = {q:.2f}")
    ax.set_xlabel(r"score $s = \max(0, V_\theta(x) - V^*(x))$")
    ax.set_ylabel("count (log)")
    ax.set_title(f"Member {seed}: {len(scores)} calibration scores, {np.mean(scores == 0):.0%} are 0 "
                 "(not drawn)", fontsize=9)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)  # beside: the tail shows
    fig.tight_layout()
    return fig

