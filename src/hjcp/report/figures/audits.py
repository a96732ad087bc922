"""The figures of the stages that test the filters: the certificate (Fig. 3b), the coverage audit's validity,
every subset against its best member, the draws, and the adaptive mode's running miscoverage."""

from __future__ import annotations

from collections.abc import Mapping

import matplotlib.ticker
import numpy as np
import pandas as pd
import seaborn as sns
from scipy import stats

from hjcp.report.figures.base import plt


def certificate(cert: pd.DataFrame, policy: str):
    """Fig. 3b: Theorem 1's Beta(N - k, k + 1) for each N_cert, with the (1 - delta) lower bound marked."""
    rows = cert[cert.policy == policy].sort_values("n_cert")
    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    lo = max(0.0, float(rows.lower_bound.min()) - 0.05)
    grid = np.linspace(lo, 1.0, 2000)
    palette = sns.color_palette("viridis", len(rows))
    for color, (_, r) in zip(palette, rows.iterrows()):
        if r.beta_a == 0:  # every trial failed: Beta(0, N + 1) is a point mass at 0
            ax.axvline(0.0, color=color, lw=2, label=f"N={r.n_cert}, k={r.k}: all trials failed, bound 0")
            continue
        density = stats.beta(r.beta_a, r.beta_b).pdf(grid)
        ax.plot(grid, density, color=color,
                label=f"N={r.n_cert}, k={r.k}: mean {r['mean']:.3f}, {1 - r.delta:.0%} lower {r.lower_bound:.3f}")
        ax.axvline(r.lower_bound, color=color, ls="--", lw=0.8)
    ax.set_xlabel(r"$P_{x_0}(J^{\pi}(x_0) > 0)$, the probability that a trial stays safe")
    ax.set_ylabel("density")
    ax.set_title(f"Phase 2 certificate of {policy} at α={rows.alpha.iloc[0]:g}; dashed: lower bounds", fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    return fig



def coverage_validity(audit: pd.DataFrame):
    """The validity figure: coverage against its target 1 - alpha, with the diagonal where they are equal,
    for (a) fresh calibration-like states and (b) deployed states; members, and the ensemble per mode."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.4), sharey=True)
    groups = [("members (Algorithm 1)", audit[audit.kind == "member"])]
    for mode, rows in audit[audit.kind == "ensemble"].groupby("mode", sort=False):
        for strategy, cells in rows.groupby("strategy", sort=False):
            groups.append((f"ensemble, {mode}, {strategy}", cells))
    low = float(audit.target.min())
    for ax, (kind, title) in zip(axes, (("fresh", "(a) fresh calibration-like states"),
                                        ("deployed", "(b) deployed states x_next"))):
        ax.plot([low, 1], [low, 1], color="0.4", ls="--", lw=1, label="coverage = 1 - α")
        for i, (label, rows) in enumerate(groups):
            rows = rows.dropna(subset=[kind])
            if rows.empty:
                continue
            if label.startswith("members"):
                for _, r in rows.groupby("policy"):
                    ax.plot(r.target, r[kind], color="0.6", lw=0.8, marker=".", ms=4)
                ax.plot([], [], color="0.6", marker=".", label=label)
                continue
            ax.errorbar(rows.target, rows[kind], yerr=[rows[kind] - rows[f"{kind}_low"],
                                                       rows[f"{kind}_high"] - rows[kind]],
                        marker="o", ms=3, capsize=2, lw=1, label=label)
        ax.set_xlabel("1 - α (target)")
        ax.set_title(title, fontsize=9)
    axes[0].set_ylabel("coverage (95% Wilson intervals)")
    axes[1].legend(fontsize=7, loc="lower right")
    fig.suptitle("Validity of the conformal bound: on or above the diagonal is valid", fontsize=10)
    fig.tight_layout()
    return fig



def subsets(table: pd.DataFrame):
    """Every ensemble of two or more members against its members' mean and its best member: violation (top)
    and success (bottom), one column per calibration mode, strategies in colour, 95% Wilson intervals."""
    modes = list(dict.fromkeys(table["mode"]))
    from hjcp.evaluate.names import parse_subset

    order = sorted(set(table.subset), key=lambda label: (len(parse_subset(label)), parse_subset(label)))
    x = {s: i for i, s in enumerate(order)}
    fig, axes = plt.subplots(2, len(modes), figsize=(5.2 * len(modes), 6.4), sharex=True, squeeze=False)
    for col, mode in enumerate(modes):
        rows = table[table["mode"] == mode]
        for row, metric in enumerate(("violation", "success")):
            ax = axes[row, col]
            reference = rows.drop_duplicates("subset")
            xs = reference.subset.map(x)
            ax.scatter(xs, reference[f"mean_{metric}"], marker="_", s=80, color="0.5", label="members' mean")
            ax.errorbar(xs, reference[f"best_{metric}"],
                        yerr=[reference[f"best_{metric}"] - reference[f"best_{metric}_low"],
                              reference[f"best_{metric}_high"] - reference[f"best_{metric}"]],
                        fmt="x", color="black", ms=5, capsize=2, lw=0.8, label="best member")
            for k, (strategy, cells) in enumerate(rows.groupby("strategy", sort=False)):
                offset = 0.18 * (k + 1)
                ax.errorbar(cells.subset.map(x) + offset, cells[metric],
                            yerr=[cells[metric] - cells[f"{metric}_low"], cells[f"{metric}_high"] - cells[metric]],
                            fmt="o", ms=3, capsize=2, lw=0.8, label=f"ensemble, {strategy}")
            ax.set_title(f"{metric} rate, {mode} calibration", fontsize=9)
            if col == 0:
                ax.set_ylabel(f"{metric} rate")
    for ax in axes[-1]:
        ax.set_xticks(range(len(order)), order, rotation=90, fontsize=6)
    axes[0, -1].legend(fontsize=7)
    fig.suptitle(f"All {len(order)} ensembles of two or more members at α = {table.alpha.iloc[0]:g}", fontsize=10)
    fig.tight_layout()
    return fig



def draws(table: pd.DataFrame, margins: Mapping[str, float]):
    """Across draws of members: each draw's difference from its best member, violation (left) and success
    (right), one row per mode and strategy, with the margins drawn."""
    configs = list(dict.fromkeys(zip(table["mode"], table["strategy"])))
    fig, axes = plt.subplots(1, 2, figsize=(9.5, 0.45 * len(configs) + 1.6), sharey=True)
    labels = [f"{mode}, {strategy}" for mode, strategy in configs]
    for ax, event, sign in ((axes[0], "violation", 1), (axes[1], "success", -1)):
        for i, (mode, strategy) in enumerate(configs):
            d = table[(table["mode"] == mode) & (table["strategy"] == strategy)][f"{event}_difference"].to_numpy()
            jitter = np.linspace(-0.18, 0.18, len(d)) if len(d) > 1 else np.zeros(len(d))
            ax.scatter(d, i + jitter, s=9, alpha=0.6, color=f"C{i % 10}")
            ax.plot([d.mean()] * 2, [i - 0.3, i + 0.3], color="black", lw=1.5)
        ax.axvline(0.0, color="0.6", lw=0.8)
        ax.axvline(sign * margins[event], color="tab:red", lw=0.8, ls="--", label=f"margin {margins[event]:g}")
        ax.set_xlabel(f"{event} rate: ensemble - best member")
        ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(5))
        ax.legend(fontsize=7, loc="lower right")
    axes[0].set_yticks(range(len(configs)), labels, fontsize=7)
    axes[0].invert_yaxis()
    fig.suptitle(f"{table.subset.nunique()} draws of {int(table['size'].iloc[0])} members, α = "
                 f"{table.alpha.iloc[0]:g}: each dot a draw, each bar the mean", fontsize=9)
    fig.tight_layout()
    return fig



def adaptive(trials: pd.DataFrame, alpha: float):
    """The adaptive mode's running miscoverage at release states over its sequence, one panel per distribution:
    the full ensemble thick, with its fixed modes on the same trials dashed (the paper's) and dotted
    (closed_loop_tested), each member's adaptive filter thin, and the full ensemble's long-run envelope."""
    from hjcp.safety.adaptive import radii_at_batch_ends, running_miscoverage

    shifts = list(dict.fromkeys(trials["shift"]))
    fig, axes = plt.subplots(1, len(shifts), figsize=(4.2 * len(shifts), 3.6), sharey=True, squeeze=False)
    styles = {"adaptive": "-", "per_member": "--", "closed_loop_tested": ":"}
    controllers = list(dict.fromkeys(trials.controller))
    colors = {c: f"C{i % 10}" for i, c in enumerate(controllers)}
    top = 0.0
    for ax, shift in zip(axes[0], shifts):
        part = trials[trials["shift"] == shift]
        for controller in controllers:
            ensemble = controller.startswith("ensemble")
            for mode, style in styles.items():
                if not ensemble and mode != "adaptive":  # the members' fixed modes are in the table
                    continue
                rows = part[(part.controller == controller) & (part["mode"] == mode)].sort_values("trial")
                released = rows[rows.released.astype(bool)]
                if released.empty:
                    continue
                running = running_miscoverage(np.ones(len(released)), released.error.to_numpy())
                x = np.arange(1, len(released) + 1)
                ax.plot(x, running, style, color=colors[controller], lw=2.0 if ensemble else 0.8,
                        alpha=1.0 if ensemble else 0.6,
                        label=f"{controller}, {mode}")
                top = max(top, float(np.nanmax(running[len(running) // 10:])))
                if ensemble and mode == "adaptive":  # the radius holds at the end of each batch
                    ends, radius = radii_at_batch_ends(float(rows.q.iloc[0]), float(rows.eta.iloc[0]),
                                                       released.score.to_numpy(), released.batch.to_numpy())
                    ax.fill_between(ends, np.maximum(0, alpha - radius), alpha + radius, color="0.85", zorder=0,
                                    step="post")
        ax.axhline(alpha, color="black", lw=0.8)
        ax.set_title(f"distribution: {shift}", fontsize=9)
        ax.set_xlabel("release states scored so far")
        ax.set_xscale("log")
    axes[0, 0].set_ylabel("running miscoverage at release")
    axes[0, 0].set_ylim(0, min(1.0, max(3 * alpha, 1.15 * top)))
    axes[0, 0].legend(fontsize=6, loc="upper right")
    fig.tight_layout()
    return fig
