import math

import pytest
import torch

from hjcp.lab.diagnostics import discounted_return


def test_discounted_return_by_hand():
    # margins 3, 2, 4 with gamma 1/2: v2 = 4, v1 = 1 + min(2, 4)/2 = 2, v0 = 1.5 + min(3, 2)/2 = 2.5
    margins = torch.tensor([[3.0, 1.0], [2.0, -1.0], [4.0, 5.0]])
    v = discounted_return(margins, 0.5)
    # second column: v2 = 5, v1 = -0.5 + min(-1, 5)/2 = -1, v0 = 0.5 + min(1, -1)/2 = 0
    assert v.tolist() == pytest.approx([2.5, 0.0])


def test_timeout_endings_classify_each_timed_out_trial_by_its_last_state():
    from hjcp.lab.diagnostics import timeout_endings
    from hjcp.core.rollout import Rollout

    horizon, n = 3, 3
    states = torch.zeros(horizon + 1, n, 10)
    states[0, :, 0] = torch.tensor([0.8, 0.2, 0.5])  # x_f at the start
    # trial 0 times out reversing in front of the oncoming vehicle; trial 1 times out driving on past it;
    # trial 2 succeeds after two steps and is left out
    states[3, 0, [1, 4, 5]] = torch.tensor([4.0, 1.0, -1.0])
    states[3, 1, [1, 4, 5]] = torch.tensor([4.0, 9.0, 0.5])
    states[2, 2, 4] = 20.0
    out = Rollout(violated=torch.tensor([False, False, False]), success=torch.tensor([False, False, True]),
                  timed_out=torch.tensor([True, True, False]), steps=torch.tensor([3, 3, 2]),
                  margin_min=torch.ones(n), safe_steps=torch.tensor([3, 0, 1]), switches=torch.tensor([2, 0, 1]),
                  states=states, sources=torch.zeros(horizon, n, dtype=torch.long))
    endings = timeout_endings(out)
    assert endings.trial.tolist() == [0, 1]
    assert endings.reversing.tolist() == [True, False]
    assert endings.behind_front.tolist() == [True, False]
    assert endings.x_f_start.tolist() == pytest.approx([0.8, 0.2])
    assert endings.v_e_end.tolist() == pytest.approx([-1.0, 0.5])
    assert endings.safe_fraction.tolist() == pytest.approx([1.0, 0.0])
    assert endings.switches.tolist() == [2, 0]
    with pytest.raises(ValueError, match="record=True"):
        timeout_endings(Rollout(out.violated, out.success, out.timed_out, out.steps, out.margin_min,
                                out.safe_steps, out.switches))


def test_front_passes_gives_the_lateral_offset_where_the_ego_first_draws_level():
    from hjcp.lab.diagnostics import front_passes
    from hjcp.core.rollout import Rollout

    states = torch.zeros(3, 2, 10)
    states[:, :, 1] = 5.0  # the front vehicle's y, fixed here
    states[:, :, 0] = torch.tensor([0.8, 0.5])
    states[:, 0, 4] = torch.tensor([0.0, 5.0, 6.0])  # trial 0 draws level at step 1 ...
    states[:, 0, 3] = torch.tensor([1.0, 1.6, 0.1])  # ... 0.8 to the right of x_f = 0.8
    states[:, 1, 4] = torch.tensor([0.0, 1.0, 2.0])  # trial 1 never does
    out = Rollout(*(torch.zeros(2, dtype=torch.bool),) * 3, torch.full((2,), 2), torch.ones(2),
                  torch.zeros(2, dtype=torch.long), torch.zeros(2, dtype=torch.long), states=states)
    offsets = front_passes(out)
    assert offsets[0] == pytest.approx(0.8) and math.isnan(offsets[1])


def test_first_handovers_reads_the_state_at_each_trials_first_step_on_pi_safe():
    from hjcp.core.protocols import NOMINAL
    from hjcp.lab.diagnostics import first_handovers
    from hjcp.core.rollout import Rollout

    horizon = 4
    states = torch.zeros(horizon + 1, 3, 10)
    states[:, 0, 3] = torch.tensor([1.0, 1.1, 1.2, 1.3, 1.4])  # trial 0: x_e climbs by 0.1 a step
    states[:, 0, 8] = 3.0  # the lateral vehicle's y; the ego's stays 0
    sources = torch.full((horizon, 3), NOMINAL)
    sources[1:, 0] = 0  # trial 0 hands over at step 1; trial 1 never does; trial 2 at step 0
    sources[0, 2] = 0
    out = Rollout(violated=torch.tensor([False, False, True]), success=torch.tensor([False, True, False]),
                  timed_out=torch.tensor([True, False, False]), steps=torch.tensor([4, 4, 1]), margin_min=torch.ones(3),
                  safe_steps=torch.tensor([3, 0, 1]), switches=torch.tensor([1, 0, 1]), states=states, sources=sources)
    h = first_handovers(out, lookahead=2)
    assert h.trial.tolist() == [0, 2] and h.step.tolist() == [1, 0]
    assert h.x_e.tolist() == pytest.approx([1.1, 0.0])
    assert h.x_e_moved.tolist() == pytest.approx([0.2, 0.0])
    assert h.lateral_lead.tolist() == pytest.approx([3.0, 0.0])
    assert list(h.outcome) == ["timeout", "violation"]
