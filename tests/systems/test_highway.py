import math

import pytest
import torch

from hjcp.systems.highway import INITIAL_HIGH, INITIAL_LOW, Highway

# [x_f, y_f, v_f, x_e, y_e, v_e, theta_e, x_l, y_l, v_l]
X = [0.5, 12.0, 1.0, 1.0, 2.0, 2.0, math.pi / 3, 1.8, 6.0, 1.2]


def test_step_matches_hand_computation():
    env = Highway()
    x = torch.tensor([X], dtype=torch.float64)
    u = torch.tensor([[0.5, -0.25]], dtype=torch.float64)
    x1 = env.step(x, u)[0].tolist()
    # ego: cos(pi/3) = 0.5, sin(pi/3) = sqrt(3)/2; accel 2*0.5 = 1, omega 2*(-0.25) = -0.5
    expected = [0.5, 12.0 - 0.1, 1.0, 1.0 + 0.1 * 2.0 * 0.5, 2.0 + 0.1 * 2.0 * math.sqrt(3) / 2,
                2.0 + 0.1, math.pi / 3 - 0.05, 1.8, 6.0 + 0.12, 1.2]
    assert x1 == pytest.approx(expected, abs=1e-12)


def test_lateral_option_reverses_both_other_vehicles():
    x = torch.tensor([X], dtype=torch.float64)
    u = torch.zeros(1, 2, dtype=torch.float64)
    x1 = Highway(oncoming="lateral").step(x, u)[0]
    assert x1[1].item() == pytest.approx(12.0 + 0.1)  # front now drives with the ego
    assert x1[8].item() == pytest.approx(6.0 - 0.12)  # lateral comes towards it


def test_step_uses_pre_step_state_and_clamps_controls():
    env = Highway()
    x = torch.tensor([X], dtype=torch.float64)
    big = env.step(x, torch.tensor([[5.0, -5.0]], dtype=torch.float64))
    unit = env.step(x, torch.tensor([[1.0, -1.0]], dtype=torch.float64))
    assert torch.equal(big, unit)
    # position uses the old heading and speed, not the updated ones
    assert big[0, 3].item() == pytest.approx(1.0 + 0.1 * 2.0 * math.cos(math.pi / 3))


def test_margin_known_points():
    env = Highway()
    x = torch.tensor(
        [
            # ego at the road centre, both vehicles far: the road term gives 10*1
            [1.0, 50.0, 1.0, 1.0, 0.0, 1.0, 1.5, 1.0, -50.0, 1.0],
            # front vehicle 0.3 straight ahead: 10*(0.3-0.5) = -2
            [1.0, 0.3, 1.0, 1.0, 0.0, 1.0, 1.5, 1.0, -50.0, 1.0],
            # lateral vehicle at distance 0.6 (3-4-5 triangle scaled): 10*(0.6-0.5) = 1
            [1.0, 50.0, 1.0, 1.0, 0.0, 1.0, 1.5, 1.36, 0.48, 1.0],
            # ego 0.05 from the left edge: 0.5; and outside the road: negative
            [1.0, 50.0, 1.0, 0.05, 0.0, 1.0, 1.5, 1.0, -50.0, 1.0],
            [1.0, 50.0, 1.0, 2.2, 0.0, 1.0, 1.5, 1.0, -50.0, 1.0],
        ],
        dtype=torch.float64,
    )
    h = env.margin(x)
    assert h.tolist() == pytest.approx([10.0, -2.0, 1.0, 0.5, -2.0])
    assert env.is_failure(x).tolist() == [False, True, False, False, True]


def test_sample_initial_in_box_and_reproducible():
    env = Highway()
    a = env.sample_initial(4000, generator=torch.Generator().manual_seed(3))
    b = env.sample_initial(4000, generator=torch.Generator().manual_seed(3))
    assert torch.equal(a, b)
    low, high = torch.tensor(INITIAL_LOW), torch.tensor(INITIAL_HIGH)
    assert bool(((a >= low) & (a <= high)).all())
    # every coordinate spreads over its interval
    span = (a.max(0).values - a.min(0).values) / (high - low)
    assert bool((span > 0.95).all())


def test_dtype_and_shape_follow_input():
    env = Highway()
    x = env.sample_initial(5, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    assert x.dtype == torch.float64
    assert env.step(x, torch.zeros(5, 2, dtype=torch.float64)).dtype == torch.float64
    assert env.margin(x).shape == (5,)


def test_bad_arguments_name_the_problem():
    with pytest.raises(ValueError, match="oncoming"):
        Highway(oncoming="rear")
    with pytest.raises(TypeError, match="Generator"):
        Highway().sample_initial(3, generator=None)
    with pytest.raises(ValueError, match="last dimension 10"):
        Highway().margin(torch.zeros(3, 9))
    with pytest.raises(ValueError, match="u must have shape"):
        Highway().step(torch.zeros(3, 10), torch.zeros(3, 3))


def test_progress_is_the_forward_speed_after_the_step():
    from hjcp.systems.highway import THETA_E, V_E

    env = Highway()
    x = env.sample_initial(64, generator=torch.Generator().manual_seed(3), dtype=torch.float64)
    u = torch.rand(64, 2, generator=torch.Generator().manual_seed(4), dtype=torch.float64) * 2 - 1
    after = env.step(x, u)
    assert torch.allclose(env.progress(x, u), after[:, V_E] * torch.sin(after[:, THETA_E]), rtol=0, atol=1e-12)
    u = u.clone().requires_grad_(True)
    env.progress(x, u).sum().backward()
    # more throttle is more forward speed whenever the ego points forward (all headings of the box do)
    assert bool((u.grad[:, 0] > 0).all())


def test_hard_reset_is_the_encounter_box_inside_the_papers_box():
    from hjcp.systems.highway import HARD_HIGH, HARD_LOW

    env = Highway()
    a = env.hard_reset(4000, generator=torch.Generator().manual_seed(4))
    assert torch.equal(a, env.hard_reset(4000, generator=torch.Generator().manual_seed(4)))
    low, high = torch.tensor(HARD_LOW), torch.tensor(HARD_HIGH)
    assert bool(((a >= low) & (a <= high)).all())
    assert bool((low >= torch.tensor(INITIAL_LOW)).all() and (high <= torch.tensor(INITIAL_HIGH)).all())
    # the front vehicle in pi_nom's path (it steers to x = 1), the lateral one close ahead of the ego
    assert float(a[:, 0].min()) >= 0.6 and float((a[:, 8] - a[:, 4]).max()) <= 8.0
