import math

import pytest
import torch

from hjcp.core.nominal import NominalController
from hjcp.systems.highway import Highway, nominal_action


def state(x_e=1.0, v_e=2.0, theta=math.pi / 2):
    return torch.tensor([[0.5, 12.0, 1.0, x_e, 2.0, v_e, theta, 1.8, 6.0, 1.0]], dtype=torch.float64)


def act(**kw):
    accel, steer = nominal_action(state(**kw))[0].tolist()
    return accel, steer


def test_cruise_when_aligned_in_the_centre():
    # e = 0, centre pull 0, speed at target: zero commands
    assert act() == pytest.approx((0.0, 0.0), abs=1e-12)
    # below target speed: 0.5 (2 - 1.2) = 0.4
    assert act(v_e=1.2)[0] == pytest.approx(0.4)
    # far below: clipped to 0.5
    assert act(v_e=0.6)[0] == pytest.approx(0.5)


def test_heading_error_is_proportional_and_clipped():
    # theta = pi/2 - 0.4: e = 0.4, steer 0.2 (not aligned: v_e = 2 > 1 brakes -0.3)
    accel, steer = act(theta=math.pi / 2 - 0.4)
    assert steer == pytest.approx(0.2)
    assert accel == pytest.approx(-0.3)
    # e = -1.2 is clipped to -0.5
    assert act(theta=math.pi / 2 + 1.2)[1] == pytest.approx(-0.5)


def test_heading_outside_the_cone_forces_a_turn_back():
    # theta < pi/4: steer at least 0.5; theta > 3pi/4: at most -0.5
    assert act(theta=0.5)[1] == pytest.approx(0.5)
    assert act(theta=2.5)[1] == pytest.approx(-0.5)


def test_angle_wrap_uses_theta_mod_two_pi():
    # theta = pi/2 + 2 pi is aligned after the mod: e = 0 ... but theta > 3pi/4 forces -0.5
    assert act(theta=math.pi / 2 + 2 * math.pi)[1] == pytest.approx(-0.5)
    # theta = pi/2 - 2 pi: e = 0, then theta < pi/4 forces +0.5
    assert act(theta=math.pi / 2 - 2 * math.pi)[1] == pytest.approx(0.5)


def test_road_edges_and_centre_pull():
    assert act(x_e=0.1)[1] == pytest.approx(-0.8)
    assert act(x_e=1.9)[1] == pytest.approx(0.8)
    # x_e = 0.5: steer 0 - 0.2 * 0.5 = -0.1 (towards the centre, +x)
    assert act(x_e=0.5)[1] == pytest.approx(-0.1)
    assert act(x_e=1.5)[1] == pytest.approx(0.1)


def test_speed_branches():
    assert act(v_e=0.3)[0] == pytest.approx(0.8)  # slow and aligned
    assert act(v_e=3.5)[0] == pytest.approx(-0.5)  # too fast
    assert act(v_e=0.3, theta=math.pi / 2 + 0.5)[0] == pytest.approx(0.1)  # slow, not aligned
    assert act(v_e=1.5, theta=math.pi / 2 + 0.5)[0] == pytest.approx(-0.3)  # not aligned, v > 1


def test_acceleration_capped_near_the_edges():
    assert act(x_e=0.25, v_e=0.3)[0] == pytest.approx(0.2)
    assert act(x_e=1.75, v_e=0.3)[0] == pytest.approx(0.2)
    assert act(x_e=1.75, v_e=3.5)[0] == pytest.approx(-0.5)  # the cap only lowers


def test_batched_rows_equal_single_rows_and_bounds():
    g = torch.Generator().manual_seed(0)
    x = torch.rand(500, 10, generator=g, dtype=torch.float64) * 8 - 2
    u = nominal_action(x)
    assert u.shape == (500, 2)
    assert bool((u.abs() <= 1).all())
    for i in (0, 17, 499):
        assert torch.equal(u[i], nominal_action(x[i : i + 1])[0])


def test_controller_reports_nominal_source():
    d = NominalController(Highway()).decide(state())
    assert d.source.tolist() == [-1]
