import pytest
import torch

from hjcp.diagnostics import discounted_return


def test_discounted_return_by_hand():
    # margins 3, 2, 4 with gamma 1/2: v2 = 4, v1 = 1 + min(2, 4)/2 = 2, v0 = 1.5 + min(3, 2)/2 = 2.5
    margins = torch.tensor([[3.0, 1.0], [2.0, -1.0], [4.0, 5.0]])
    v = discounted_return(margins, 0.5)
    # second column: v2 = 5, v1 = -0.5 + min(-1, 5)/2 = -1, v0 = 0.5 + min(1, -1)/2 = 0
    assert v.tolist() == pytest.approx([2.5, 0.0])
