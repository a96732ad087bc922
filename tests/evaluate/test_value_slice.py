"""The value slice: the ego moved over a grid through one scene, with V, V - q_hat and V* at each grid state."""

import numpy as np
import torch

from conftest import ColumnMember
from hjcp.evaluate.value_slice import ego_grid, value_slice
from hjcp.safety.calibration import safe_return
from hjcp.systems.highway import X_E, Y_E, Highway


class EgoMember(ColumnMember):
    """V(x) = y_e - 3, and a constant pi_safe; gamma as a member's."""

    gamma = 0.99

    def __init__(self):
        super().__init__(Y_E, 0.0, offset=3.0)


def test_the_grid_moves_the_ego_only_and_the_slices_are_the_members_values_there():
    env = Highway()
    scene = env.sample_initial(1, generator=torch.Generator().manual_seed(0))[0]
    xs, ys = np.linspace(0.0, 2.0, 5), np.linspace(0.0, 8.0, 3)
    states = ego_grid(env, scene, xs, ys)
    assert states.shape == (15, 10)
    others = [i for i in range(10) if i not in (X_E, Y_E)]
    assert torch.equal(states[:, others], scene[others].expand(15, -1))
    # row-major over y then x: row r, column c is (xs[c], ys[r])
    assert torch.allclose(states[7, [X_E, Y_E]], torch.tensor([xs[2], ys[1]], dtype=states.dtype))

    member = EgoMember()
    data = value_slice(env, {4: member}, {4: 1.5}, scene, x_values=xs, y_values=ys)
    assert data.value.shape == data.released.shape == data.rollout.shape == (1, 3, 5)
    # V = y_e - 3 by construction: the same in every column, ys - 3 down the rows
    assert np.allclose(data.value[0], (ys - 3.0)[:, None].repeat(5, axis=1))
    assert np.allclose(data.released[0], data.value[0] - 1.5) and data.q_hat == (1.5,)
    expected = safe_return(env, member, states, member.gamma).double().numpy().reshape(3, 5)
    assert np.allclose(data.rollout[0], expected)
    assert np.allclose(data.margin, env.margin(states).double().numpy().reshape(3, 5))
