"""The paper's figures, readable without the paper: every rate is drawn with its 95% Wilson interval."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.ticker  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import seaborn as sns  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402
from scipy import stats  # noqa: E402

from hjcp.core.protocols import NOMINAL  # noqa: E402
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


def _yerr(frame: pd.DataFrame, metric: str) -> np.ndarray:
    rate = frame[f"{metric}_rate"].to_numpy()
    return np.vstack([rate - frame[f"{metric}_low"].to_numpy(), frame[f"{metric}_high"].to_numpy() - rate])


def robustness(summary: pd.DataFrame, controllers: Sequence[str], titles: Sequence[str]):
    """Fig. 2: violation and success bars across alpha for the ensemble and each member."""
    fig, axes = plt.subplots(1, len(controllers), figsize=(2.6 * len(controllers), 3.0), sharey=True)
    axes = np.atleast_1d(axes)
    for ax, controller, title in zip(axes, controllers, titles):
        cells = summary[summary.controller == controller].sort_values("alpha")
        x = np.arange(len(cells))
        for offset, metric, color in ((-0.2, "violation", VIOLATION), (0.2, "success", SUCCESS)):
            ax.bar(x + offset, cells[f"{metric}_rate"], width=0.4, color=color, label=metric,
                   yerr=_yerr(cells, metric), capsize=2, error_kw={"lw": 0.8})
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
            ax.errorbar(cells.alpha, cells[f"{metric}_rate"], yerr=_yerr(cells, metric), marker=".", capsize=2,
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


def strategies(summary: pd.DataFrame, controllers: Mapping[str, str]):
    """Fig. 3a: the ensemble's strategies against each other across alpha, as line plots with intervals and
    as the paper's radar. ``controllers`` maps a strategy's name to its controller in ``summary``."""
    fig = plt.figure(figsize=(9, 7))
    frames = {name: summary[summary.controller == c].sort_values("alpha") for name, c in controllers.items()}
    for col, metric in enumerate(("success", "violation")):
        ax = fig.add_subplot(2, 2, col + 1)
        for name, cells in frames.items():
            ax.errorbar(cells.alpha, cells[f"{metric}_rate"], yerr=_yerr(cells, metric), marker="o",
                        capsize=3, label=name)
        ax.set_xlabel(r"$\alpha$")
        ax.set_ylabel(f"{metric} rate")
        ax.set_title(f"{metric.capitalize()} rate, 95% Wilson intervals")
        ax.set_ylim(bottom=0)
        ax.legend()
        radar = fig.add_subplot(2, 2, col + 3, projection="polar")
        alphas = next(iter(frames.values())).alpha.to_numpy()
        angles = np.linspace(0, 2 * np.pi, len(alphas), endpoint=False)
        for name, cells in frames.items():
            r = cells[f"{metric}_rate"].to_numpy()
            radar.plot(np.append(angles, angles[0]), np.append(r, r[0]), marker="o", label=name)
        step = RADAR_RING_STEP[metric]
        largest = float(max(f[f"{metric}_rate"].max() for f in frames.values()))
        top = min(step * max(np.ceil(largest / step - 1e-9), 1), 1.0)
        radar.set_ylim(0, top)  # the centre is 0, as in the paper
        radar.set_yticks(np.arange(step, top + step / 2, step))
        radar.set_yticklabels([f"{r:.2f}" for r in np.arange(step, top + step / 2, step)], fontsize=7)
        radar.set_rlabel_position(90 / len(alphas))  # the ring labels sit between two alpha spokes
        radar.set_xticks(angles, [f"α={a:g}" for a in alphas], fontsize=7)
        radar.set_title(f"{metric.capitalize()} (radar, as in the paper)", fontsize=9)
    fig.suptitle("The ensemble under each switching strategy and calibration mode", fontsize=10)
    fig.tight_layout()
    return fig


# Figures drawn from the summary of evaluation cells (``hjcp.evaluate.cells.summarize``), by name: a new one is
# its function and one entry here, and one entry in the workflow's CELL_FIGURES (workflow/rules/figures.smk).
CELL_FIGURES = {"robustness": robustness, "alpha_curves": alpha_curves, "strategies": strategies}


def cell_figure(name: str):
    """The drawing function ``name`` of ``CELL_FIGURES``; an unknown name is an error that lists the known."""
    if name not in CELL_FIGURES:
        raise ValueError(f"unknown cell figure {name!r}; known: {sorted(CELL_FIGURES)}")
    return CELL_FIGURES[name]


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


def scene_runs(env, controllers: Mapping[str, object], candidates) -> tuple[np.ndarray, dict]:
    """Fig. 4's trials: the first candidate initial state on which pi_nom alone fails (the case a filter is
    for; the first candidate if none fails), run under each titled controller. ``controllers`` starts with
    pi_nom. Returns ``x0`` and ``runs`` as ``environment`` takes them."""
    from hjcp.core.rollout import first_failing, simulate

    x0 = first_failing(env, next(iter(controllers.values())), candidates)
    runs = {}
    for title, ctrl in controllers.items():
        out = simulate(env, ctrl, x0, record=True)
        verdict = "violation" if out.violated.item() else "success" if out.success.item() else "timed out"
        runs[f"{title}\n{verdict} after {out.steps.item()} steps"] = (
            out.states[:, 0].cpu().numpy(), out.sources[:, 0].cpu().numpy(), int(out.steps.item()))
    return x0[0].cpu().numpy(), runs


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
    curve = "val_quality" in val  # train.select_by: curve (hjcp.pipeline.train_member.SELECTORS); else success at q_hat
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
    ax.legend(fontsize=7)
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
