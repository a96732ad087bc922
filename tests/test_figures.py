"""Figure functions on hand-made summaries: what the paper's captions promise."""

import numpy as np
import pandas as pd
import pytest

from hjcp import figures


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
