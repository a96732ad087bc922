"""Figure functions on hand-made summaries: what the paper's captions promise."""

import numpy as np
import pandas as pd
import pytest

from hjcp.report.figures import FIGURES, base, cells, drawing, known_answer


def _summary(rates):
    rows = []
    for controller, (violation, success) in rates.items():
        for alpha, v, s in zip((0.01, 0.06, 0.1, 0.2), violation, success):
            rows.append({"controller": controller, "alpha": alpha, "trials": 100,
                         "violation_rate": v, "violation_low": v / 2, "violation_high": min(v * 2, 1),
                         "success_rate": s, "success_low": s / 2, "success_high": min(s * 1.1, 1)})
    return pd.DataFrame(rows)


@pytest.mark.parametrize("largest_violation, rings", [(0.05, [0.04, 0.08]), (0.13, [0.04, 0.08, 0.12, 0.16])])
def test_radar_rings_step_as_the_caption_says(largest_violation, rings):
    summary = _summary({"m": ([0.01, 0.02, 0.03, largest_violation], [0.5, 0.7, 0.9, 0.95]),
                        "s": ([0.0, 0.01, 0.02, 0.02], [0.4, 0.6, 0.8, 0.9])})
    fig = cells.strategies(summary, {"multiple": "m", "single": "s"})
    success_radar, violation_radar = (ax for ax in fig.axes if ax.name == "polar")
    assert np.allclose(success_radar.get_yticks(), [0.2, 0.4, 0.6, 0.8, 1.0])
    assert np.allclose(violation_radar.get_yticks(), rings)
    assert [t.get_text() for t in violation_radar.get_yticklabels()] == [f"{r:.2f}" for r in rings]
    base.plt.close(fig)


def test_a_radar_with_many_rings_labels_a_few_of_them_from_the_outermost_in():
    """At small alphas every violation is near 1, and 25 rings of 0.04 labelled each overlapped into
    "0.040.080.12..."; the rings stay, and at most five are labelled, the outermost always."""
    summary = _summary({"m": ([0.9, 0.95, 0.97, 0.99], [0.1, 0.05, 0.03, 0.01])})
    fig = cells.strategies(summary, {"multiple": "m"})
    violation_radar = [ax for ax in fig.axes if ax.name == "polar"][1]
    rings = violation_radar.get_yticks()
    assert np.allclose(rings, np.arange(1, 26) * 0.04)  # the paper's step, to the top
    labels = [t.get_text() for t in violation_radar.get_yticklabels()]
    assert labels[-1] == "1.00" and [x for x in labels if x] == ["0.20", "0.40", "0.60", "0.80", "1.00"]
    base.plt.close(fig)
    assert cells.ring_labels([0.2, 0.4, 0.6]) == ["0.20", "0.40", "0.60"]
    assert cells.ring_labels([0.1 * k for k in range(1, 7)], most=2) == ["", "", "0.30", "", "", "0.60"]


def test_a_configuration_at_fewer_alphas_shows_at_its_own_spokes_of_the_radar():
    """closed_loop_tested in `all` at tables.alpha only: one point on that alpha's spoke, no polygon, while a
    configuration at every alpha closes its polygon over the grid's spokes."""
    summary = _summary({"m": ([0.01, 0.02, 0.03, 0.04], [0.5, 0.7, 0.9, 0.95]),
                        "t": ([0.0, 0.01, 0.0, 0.0], [0.4, 0.6, 0.8, 0.9])})
    summary = summary[(summary.controller == "m") | (summary.alpha == 0.06)]
    fig = cells.strategies(summary, {"multiple": "m", "multiple_closed_loop_tested": "t"})
    radar = [ax for ax in fig.axes if ax.name == "polar"][1]
    full, one = radar.get_lines()[:2]
    spokes = np.linspace(0, 2 * np.pi, 4, endpoint=False)
    assert np.allclose(full.get_xdata(), np.append(spokes, 0)) and len(full.get_ydata()) == 5
    assert np.allclose(one.get_xdata(), [spokes[1]]) and np.allclose(one.get_ydata(), [0.01])  # alpha 0.06
    assert [t.get_text() for t in radar.get_xticklabels()] == [f"α={a:g}" for a in (0.01, 0.06, 0.1, 0.2)]
    base.plt.close(fig)


def test_every_registered_figure_has_a_drawing_function_and_a_caption():
    import inspect

    for name, entry in FIGURES.items():
        function = drawing(name)
        assert callable(function) and entry.caption.strip() and entry.category, name
        if entry.cells:  # the generic rule calls a function of cells with the summary, then the plan's arguments
            assert entry.draw.startswith("cells.") and list(inspect.signature(function).parameters)[0] == "summary"


def test_the_reports_caption_files_are_the_registrys():
    """workflow/report/figures holds each figure's caption as the registry states it, and nothing else, so a
    caption is no rule parameter: editing one reruns no job (`python -m hjcp.report.figures` writes them)."""
    from pathlib import Path

    from hjcp.report.figures import CAPTIONS, caption_files

    folder = Path(__file__).resolve().parents[2] / CAPTIONS
    kept = {p.name: p.read_text() for p in folder.glob("*.rst")}
    assert kept == caption_files(), "run: python -m hjcp.report.figures"
    import jinja2

    class Job:  # what the report's template sees of a cell_figure job
        def __init__(self, figure):
            self.wildcards = type("W", (), {"figure": figure})

    template = jinja2.Template(kept["cell_figure.rst"])
    for name in ("fig2_robustness", "member_curves", "fig3a_strategies"):
        assert template.render(snakemake=Job(name)).strip() == FIGURES[name].caption


def test_safe_sets_draws_each_members_zero_levels_where_they_lie():
    # A disc of radius 1 is the "true" set; member 7's V = 0 is the circle of radius 0.8 and its bound
    # V - q_hat = 0 the circle of radius 0.6, so each drawn level must lie at its own radius.
    p = v = np.linspace(-1.5, 1.5, 121)
    radius = np.hypot(*np.meshgrid(p, v, indexing="ij"))
    value = 0.8 - radius
    fig = known_answer.safe_sets(p, v, radius <= 1.0, 1.0 - radius, {7: (value, 0.2, 0.64), 9: (value, 0.0, 0.64)},
                            alpha=0.06)
    first, second = fig.axes[:2]
    assert first.get_title() == "member 7: IoU 0.640, q̂ = 0.200"

    def radii(ax, color):
        from matplotlib.colors import to_rgba

        lines = [c for c in ax.collections if len(c.get_edgecolor()) and len(c.get_paths())]  # not the fill
        paths = [path for c in lines if np.allclose(c.get_edgecolor()[0], to_rgba(color)) for path in c.get_paths()]
        assert paths, color
        return np.concatenate([np.hypot(*path.vertices.T) for path in paths])

    assert np.allclose(radii(first, base.VIOLATION), 0.8, atol=0.02)
    assert np.allclose(radii(first, base.SUCCESS), 0.6, atol=0.02)
    assert np.allclose(radii(second, base.SUCCESS), 0.8, atol=0.02)  # q_hat = 0: the bound is V itself
    assert np.allclose(radii(first, "k"), 1.0, atol=0.03)
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels[:3] == ["true safe set", "its boundary", "grid value = 0"]
    base.plt.close(fig)
