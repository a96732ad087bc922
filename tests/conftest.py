import torch

from hjcp.env import V_F, V_L, X_F, X_L

# Coordinates that one environment step leaves unchanged: a member that reads
# its value from one of them has a lower bound the test sets directly.
FIXED = (X_F, V_F, X_L, V_L)


class ColumnMember:
    """V(x) = x[:, col] - offset; pi_safe(x) = a constant control that identifies the member."""

    def __init__(self, col: int, label: float, offset: float = 0.0):
        self.col, self.label, self.offset = col, label, offset
        self.calls = 0

    def value(self, x):
        return x[:, self.col] - self.offset

    def action(self, x):
        self.calls += x.shape[0]
        return torch.tensor([-0.9, self.label], dtype=x.dtype).expand(x.shape[0], 2).clone()


def state_with(values, dtype=torch.float64):
    """One row per entry of ``values``; entry i sets the FIXED coordinates of row i."""
    rows = []
    for vals in values:
        x = torch.tensor([0.5, 12.0, 1.0, 1.0, 2.0, 2.0, 1.5707963, 1.8, 6.0, 1.0], dtype=dtype)
        for col, v in zip(FIXED, vals):
            x[col] = v
        rows.append(x)
    return torch.stack(rows)
