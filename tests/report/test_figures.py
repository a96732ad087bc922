"""Figure functions on hand-made summaries: what the paper's captions promise."""

import numpy as np
import pandas as pd
import pytest

from hjcp.report import figures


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
    fig = figures.strategies(summary, {"multiple": "m", "single": "s"})
    success_radar, violation_radar = (ax for ax in fig.axes if ax.name == "polar")
    assert np.allclose(success_radar.get_yticks(), [0.2, 0.4, 0.6, 0.8, 1.0])
    assert np.allclose(violation_radar.get_yticks(), rings)
    assert [t.get_text() for t in violation_radar.get_yticklabels()] == [f"{r:.2f}" for r in rings]
    figures.plt.close(fig)


def test_safe_sets_draws_each_members_zero_levels_where_they_lie():
    # A disc of radius 1 is the "true" set; member 7's V = 0 is the circle of radius 0.8 and its bound
    # V - q_hat = 0 the circle of radius 0.6, so each drawn level must lie at its own radius.
    p = v = np.linspace(-1.5, 1.5, 121)
    radius = np.hypot(*np.meshgrid(p, v, indexing="ij"))
    value = 0.8 - radius
    fig = figures.safe_sets(p, v, radius <= 1.0, 1.0 - radius, {7: (value, 0.2, 0.64), 9: (value, 0.0, 0.64)},
                            alpha=0.06)
    first, second = fig.axes[:2]
    assert first.get_title() == "member 7: IoU 0.640, q̂ = 0.200"

    def radii(ax, color):
        from matplotlib.colors import to_rgba

        lines = [c for c in ax.collections if len(c.get_edgecolor()) and len(c.get_paths())]  # not the fill
        paths = [path for c in lines if np.allclose(c.get_edgecolor()[0], to_rgba(color)) for path in c.get_paths()]
        assert paths, color
        return np.concatenate([np.hypot(*path.vertices.T) for path in paths])

    assert np.allclose(radii(first, figures.VIOLATION), 0.8, atol=0.02)
    assert np.allclose(radii(first, figures.SUCCESS), 0.6, atol=0.02)
    assert np.allclose(radii(second, figures.SUCCESS), 0.8, atol=0.02)  # q_hat = 0: the bound is V itself
    assert np.allclose(radii(first, "k"), 1.0, atol=0.03)
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels[:3] == ["true safe set", "its boundary", "grid value = 0"]
    figures.plt.close(fig)
