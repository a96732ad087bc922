"""The training benchmark's FLOP count: what torch counts for a run is the learner's work, so it must grow with
the updates by the FLOPs of one update, which a hand count of the networks bounds from below."""

import re

from hjcp.lab import bench


def _learner_line(capsys, updates: int) -> tuple[float, float]:
    bench.main(["train", "--updates", str(updates), "--trials", "5", "--flops"])
    out = capsys.readouterr().out
    found = re.search(r"learner: (\d+) GFLOP counted by FlopCounterMode \(([\d.]+) per update\)", out)
    assert found, out
    share = re.search(r"achieved/peak (\d+)%", out)
    assert share and 0 < int(share.group(1)) < 200, out
    return float(found.group(1)), float(found.group(2))


def test_the_learners_flops_per_update_are_at_least_its_networks_matmuls(capsys):
    from hjcp.learn.config import DDPGConfig
    from hjcp.lab.bench import highway_recipe

    recipe = DDPGConfig.from_dict(highway_recipe("config.yaml"))
    (h1, h2), batch = recipe.hidden_sizes, recipe.batch_size
    # One update at least: the critic's forward and backward on a batch (3 matmuls each way, about 2x for the
    # backward's two products), the target actor and critic forward for the backup; a multiply-add is 2 FLOPs.
    critic = 12 * h1 + h1 * h2 + h2  # (state + action) x h1, h1 x h2, h2 x 1, about: 10-D state, 2-D action
    actor = 10 * h1 + h1 * h2 + h2 * 2
    lower = 2 * batch * (3 * critic + actor + critic)
    _, per_update = _learner_line(capsys, 12)
    assert per_update * 1e9 >= lower * 0.99
