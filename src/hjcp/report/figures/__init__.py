"""The paper's figures and ours, each registered once here with its caption; every rate is drawn with its 95%
Wilson interval.

``FIGURES`` names every figure the workflow draws: the drawing function behind it, the caption the
Snakemake report shows under it, and its category there. The drawing functions live in the modules below,
by what they draw from, and each figure is written as ``.pdf`` and ``.png`` by ``base.save``:

* ``cells``: from the summary of evaluation cells (Fig. 2, the members' alpha curves, Fig. 3a);
* ``members``: one member's training log and calibration scores;
* ``scene``: the highway's scenes (Fig. 4 and the value slice);
* ``audits``: the certificate (Fig. 3b), the coverage audit, the subsets, the draws and the adaptive mode;
* ``known_answer``: a known-answer system's safe sets.

This module imports no plotting library, so the workflow's plan reads the captions for free.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Figure:
    """One figure: ``draw`` names its drawing function as ``module.function`` of this package; ``cells`` marks
    one drawn from the summary of evaluation cells (a function of ``cells``) by the workflow's one generic rule,
    which calls it with the summary and the arguments that the plan gives
    (``hjcp.pipeline.plan.Plan.cell_figures``). The caption is what the Snakemake report shows under it
    (``caption_files``)."""

    draw: str
    caption: str
    category: str = "Figures"
    subcategory: str | None = None
    cells: bool = False


FIGURES = {
    "fig2_robustness": Figure(
        "cells.robustness",
        "Violation (blue) and success (orange) rates across alpha for the ensemble (multiple) and each member, "
        "with 95% Wilson intervals (the paper's Figure 2).", cells=True),
    "member_curves": Figure(
        "cells.alpha_curves",
        "Each member under Algorithm 1 across the alpha grid: violation (blue) and success (orange) rates with "
        "95% Wilson intervals, on the evaluation trials. The dashed line is the quality bar's violation bound "
        "(``quality.max_violation``); the dotted line marks the alpha of highest success among the alphas within "
        "it. ``python -m hjcp.lab.probes quality`` makes the same choice on a selection stream and reports it on "
        "a disjoint one.", cells=True),
    "fig3a_strategies": Figure(
        "cells.strategies",
        "The full ensemble's switching strategies (single, multiple) in each calibration mode across alpha: line "
        "plots with 95% Wilson intervals, and the paper's radar form (Figure 3a). A mode calibrated by rollouts "
        "shows at the alphas at which the run evaluates it (``evaluation.rollout_every_alpha``).", cells=True),
    "fig3b_certificate": Figure(
        "audits.certificate",
        "Theorem 1's Beta(N_cert - k, k + 1) densities of the ensemble's safety probability for each N_cert, with "
        "the (1-delta) lower bounds dashed (Figure 3b)."),
    "fig4_env": Figure(
        "scene.environment",
        "The highway task: road, the three vehicles at a sampled initial state on which pi_nom fails, and the "
        "ego's path under pi_nom and under the ensemble filter, with the steps on pi_safe and the switch points "
        "marked."),
    "value_slice": Figure(
        "scene.value_slice",
        "The learned values of each member (rows) over the ego's position, in Fig. 4's scene (the first sampled "
        "initial state from which pi_nom alone fails), the other vehicles (dots) and the ego's speed and heading "
        "held: V, V - q_hat at ``tables.alpha`` (the filter releases pi_nom where it is positive) and V*, the "
        "discounted safety return of the member's own pi_safe rolled out from each state. Solid: each panel's "
        "zero level; dashed: V* = 0, the boundary of the set from which pi_safe stays safe."),
    "member_training": Figure(
        "members.training_curves",
        "Training curves of one member: critic and actor losses, mean V on fixed probe states, and the held-out "
        "validation filter; the dotted line marks the checkpoint chosen.", "Members", "Training"),
    "member_scores": Figure(
        "members.score_histogram",
        "Histogram of one member's calibration scores max(0, V_theta - V*) with q_hat(alpha) marked for each "
        "alpha of the grid.", "Members", "Calibration"),
    "coverage_validity": Figure(
        "audits.coverage_validity",
        "The coverage audit's validity figure: how often the calibrated bound that let pi_nom act held, against "
        "its target 1 - alpha, (a) on fresh calibration-like states and (b) at the deployed states x_next, for "
        "the members and the full ensemble in each calibration mode, with 95% Wilson intervals. On or above the "
        "diagonal is valid.", "Coverage"),
    "subsets": Figure(
        "audits.subsets",
        "Every ensemble of two or more members at ``tables.alpha``, under each calibration mode and strategy, "
        "against its members' mean and its best member (Table 2's rule, chosen on the selection stream): "
        "violation (top) and success (bottom) with 95% Wilson intervals."),
    "draws": Figure(
        "audits.draws",
        "Across draws of members: each draw's difference from its own best member in violation (left) and "
        "success (right), one row per calibration mode and strategy, with the non-inferiority margins dashed."),
    "adaptive": Figure(
        "audits.adaptive",
        "The adaptive mode's running miscoverage at release states (the share of scored release states so far "
        "where the deployed bound failed) over its sequence of trials, one panel per distribution: the full "
        "ensemble (thick) beside its fixed modes on the same trials (dashed: the paper's mode; dotted: "
        "closed_loop_tested), and each member's adaptive filter (thin; the members' fixed modes are in the "
        "table). The grey band is the full ensemble's deterministic long-run envelope alpha +/- (B - L + eta "
        "n_max) / (eta N) at the end of each batch; the black line is alpha."),
    "safe_sets": Figure(
        "known_answer.safe_sets",
        "Each member's learned safe set against the double integrator's true one, over the training box at "
        "``tables.alpha``: the true safe set shaded with its boundary in black, the grid value's zero level "
        "dashed, the member's ``{V > 0}`` in blue and its calibrated ``{V - q_hat > 0}``, where the filter "
        "releases pi_nom, in orange.", "Known answer"),
}


def figure(name: str) -> Figure:
    """The registry entry ``name``; an unknown name is an error that lists the known."""
    if name not in FIGURES:
        raise ValueError(f"unknown figure {name!r}; known: {sorted(FIGURES)}")
    return FIGURES[name]


def drawing(name: str):
    """The function that draws figure ``name``, imported on first use (it brings matplotlib)."""
    import importlib

    module, _, function = figure(name).draw.partition(".")
    return getattr(importlib.import_module(f"{__name__}.{module}"), function)


def cell_figures() -> list[str]:
    """The figures that the workflow's one generic rule draws from evaluation cells, in the registry's order."""
    return [name for name, entry in FIGURES.items() if entry.cells]


CAPTIONS = "workflow/report/figures"  # where the report's caption files are kept, from the repository's root


def caption_files() -> dict[str, str]:
    """The Snakemake report's caption of every figure, as files: ``<figure>.rst`` for a figure of a rule of its
    own, and ``cell_figure.rst`` for the rule that draws every figure of evaluation cells, which picks its
    figure's caption by the job's ``figure`` wildcard. Kept in the repository, written by ``python -m
    hjcp.report.figures`` (a test holds them to the registry), so that a caption is no rule parameter and
    editing one reruns no job."""
    files = {f"{name}.rst": entry.caption + "\n" for name, entry in FIGURES.items() if not entry.cells}
    branches = [f"{{% {'if' if i == 0 else 'elif'} snakemake.wildcards.figure == \"{name}\" %}}\n"
                f"{FIGURES[name].caption}\n" for i, name in enumerate(cell_figures())]
    files["cell_figure.rst"] = "".join(branches) + "{% endif %}\n"
    return files


def write_caption_files(folder=CAPTIONS) -> None:
    """Write ``caption_files`` into ``folder`` (``python -m hjcp.report.figures [folder]``)."""
    from pathlib import Path

    from hjcp.core.files import atomic_write

    for filename, text in caption_files().items():
        atomic_write(Path(folder) / filename, lambda tmp, text=text: Path(tmp).write_text(text))
