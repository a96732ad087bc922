"""A double integrator driving towards a wall: a second system whose safe set is known in closed form.

State ``(p, v)``, one control ``u`` in ``[-1, 1]`` giving the acceleration
``a_max * u``, held over each step of length ``dt`` (exact zero-order-hold
integration). The wall is at ``p = wall``; the failure set is ``p >= wall``.
Braking at full strength is the best any controller can do, so the true
(continuous-time, undiscounted) safe set is

    p + max(v, 0)^2 / (2 a_max) <= wall.

The margin is ``h = min(wall - p, margin_cap)`` before the wall and
``wall - p - crash_margin`` at or past it. Capping leaves the safe set as it
is and keeps the discounted value bounded where the wall is far. The step down
by ``crash_margin`` at the wall leaves the failure set as it is too, and makes
a crash cost the same at any speed. Without it (``crash_margin = 0``, the plain
signed distance) the states that can only just not stop hit the wall at a
crawl, with a margin barely below 0. The discounted value of such a state is
then a sum of positive margins on the way less a tiny one at the end: it is
positive although the state is doomed. So ``{V > 0}`` is larger than the safe
set, and even the exact value, with full braking as pi_safe, fails in every
trial under the paper's switching rule. With the step, the exact value's zero
set is the true safe set up to the grid, and the same filter fails only where
the trial starts outside it.
The nominal controller cruises at ``v_cruise`` towards the wall and ignores
it; a trial succeeds on docking, once ``p >= goal`` (close to the wall) at a
speed ``v <= goal_speed``. pi_nom alone never docks: it hits the wall.
The system offers no ``progress(x, u)``: the goal lies just before the wall,
so speed towards it is speed towards the failure set, and a pi_safe that broke
ties that way would learn to hit the wall (training refuses
``progress_weight > 0`` here).

``value_iteration`` computes the discounted safety value of the paper's
backup (with the learner's terminal rule) on a grid, independently of the
learner: it is the reference that learned members are checked against.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from hjcp.core.sampling import uniform_box

STATE_NAMES = ("p", "v")
P, V = 0, 1

INITIAL_LOW = (-1.0, 0.0)
INITIAL_HIGH = (1.0, 1.5)
# Training resets (and the region the safe-set IoU is measured on): both sides of the wall's
# braking boundary, moving away from the wall as well as towards it.
TRAINING_LOW = (-1.5, -1.0)
TRAINING_HIGH = (2.0, 2.5)


class DoubleIntegrator:
    """An ``hjcp.systems.Env``: the double integrator and its wall (module docstring)."""

    name = "double_integrator"
    state_dim = 2
    action_dim = 1
    state_names = STATE_NAMES
    feature_dim = 2
    training_box = (TRAINING_LOW, TRAINING_HIGH)

    def __init__(self, *, dt: float = 0.1, horizon: int = 100, wall: float = 2.0, a_max: float = 1.0,
                 goal: float = 1.8, goal_speed: float = 0.3, margin_cap: float = 1.0, v_cruise: float = 1.0,
                 crash_margin: float = 1.0):
        for label, value in (("dt", dt), ("a_max", a_max), ("margin_cap", margin_cap), ("v_cruise", v_cruise),
                             ("goal_speed", goal_speed)):
            if not value > 0:
                raise ValueError(f"{label} must be positive, got {value!r}")
        if not crash_margin >= 0:
            raise ValueError(f"crash_margin must be >= 0, got {crash_margin!r}")
        if int(horizon) != horizon or horizon < 1:
            raise ValueError(f"horizon must be a positive integer, got {horizon!r}")
        if not goal < wall:
            raise ValueError(f"goal ({goal!r}) must lie before the wall ({wall!r})")
        self.dt, self.horizon, self.wall, self.a_max = float(dt), int(horizon), float(wall), float(a_max)
        self.goal, self.goal_speed = float(goal), float(goal_speed)
        self.margin_cap, self.v_cruise, self.crash_margin = float(margin_cap), float(v_cruise), float(crash_margin)

    def options(self) -> dict:
        return {"dt": self.dt, "horizon": self.horizon, "wall": self.wall, "a_max": self.a_max, "goal": self.goal,
                "goal_speed": self.goal_speed, "margin_cap": self.margin_cap, "v_cruise": self.v_cruise,
                "crash_margin": self.crash_margin}

    def __repr__(self) -> str:
        return f"DoubleIntegrator(wall={self.wall:g}, a_max={self.a_max:g})"

    def sample_initial(self, n: int, *, generator: torch.Generator, dtype: torch.dtype = torch.float32):
        return uniform_box(INITIAL_LOW, INITIAL_HIGH, n, generator, dtype)

    def training_reset(self, n: int, *, generator: torch.Generator) -> torch.Tensor:
        return uniform_box(TRAINING_LOW, TRAINING_HIGH, n, generator)

    def step(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        _check(x, u)
        a = self.a_max * u[..., 0].clamp(-1.0, 1.0)
        p, v = x[..., P], x[..., V]
        return torch.stack((p + v * self.dt + 0.5 * a * self.dt**2, v + a * self.dt), dim=-1)

    def margin(self, x: torch.Tensor) -> torch.Tensor:
        _check(x)
        distance = self.wall - x[..., P]
        return torch.where(distance > 0, distance.clamp(max=self.margin_cap), distance - self.crash_margin)

    def is_failure(self, x: torch.Tensor) -> torch.Tensor:
        return self.margin(x) <= 0

    def reached_goal(self, x: torch.Tensor) -> torch.Tensor:
        _check(x)
        return (x[..., P] >= self.goal) & (x[..., V] <= self.goal_speed)

    def nominal_action(self, x: torch.Tensor) -> torch.Tensor:
        """Cruise control towards the wall: ``clip(2 (v_cruise - v) / a_max, -1, 1)``."""
        return (2.0 * (self.v_cruise - x[..., V:V + 1]) / self.a_max).clamp(-1.0, 1.0)

    def features(self, x: torch.Tensor) -> torch.Tensor:
        return x

    # -- the known answer ---------------------------------------------------------------------------

    def safe(self, x: torch.Tensor) -> torch.Tensor:
        """The true safe set in closed form: ``p + max(v, 0)^2 / (2 a_max) <= wall``."""
        _check(x)
        return x[..., P] + x[..., V].clamp(min=0) ** 2 / (2 * self.a_max) <= self.wall

    def value_iteration(self, gamma: float, *, points: int = 301, controls: int = 5, tol: float = 1e-7,
                        max_iterations: int = 20_000) -> "GridValue":
        """The discounted safety value on a ``points x points`` grid over the training box, by value iteration.

        ``V(x) = h(x)`` on failure states, else ``(1 - gamma) h(x) + gamma min(h(x), max_u W(x, u))`` with
        ``W = h(x')`` when ``x'`` fails and the bilinear interpolation of ``V`` at ``x'`` otherwise (the
        learner's backup and terminal rule). Next states off the grid are clamped onto it.
        """
        dtype = torch.float64
        lo = torch.tensor(TRAINING_LOW, dtype=dtype)
        hi = torch.tensor(TRAINING_HIGH, dtype=dtype)
        axes = [torch.linspace(float(lo[k]), float(hi[k]), points, dtype=dtype) for k in range(2)]
        grid = torch.stack(torch.meshgrid(*axes, indexing="ij"), dim=-1).reshape(-1, 2)
        h = self.margin(grid)
        us = torch.linspace(-1.0, 1.0, controls, dtype=dtype)
        nxt = torch.stack([self.step(grid, torch.full((grid.shape[0], 1), float(u), dtype=dtype)) for u in us])
        h_next = self.margin(nxt)  # (controls, cells)
        index, weight = _bilinear(nxt, lo, hi, points)
        value = h.clone()
        for iteration in range(1, max_iterations + 1):
            w = torch.where(h_next <= 0, h_next, (value[index] * weight).sum(-1))
            new = torch.where(h <= 0, h, (1 - gamma) * h + gamma * torch.minimum(h, w.max(0).values))
            change = float((new - value).abs().max())
            value = new
            if change < tol:
                break
        else:
            raise RuntimeError(f"value iteration did not converge in {max_iterations} iterations "
                               f"(last change {change:.3g})")
        return GridValue(value.reshape(points, points), lo, hi, float(gamma), iteration)


@dataclass(frozen=True)
class GridValue:
    """A value on a regular grid over ``[lo, hi]``; calling it interpolates bilinearly (clamped at the edges)."""

    table: torch.Tensor  # (points, points), indexed [p, v]
    lo: torch.Tensor
    hi: torch.Tensor
    gamma: float
    iterations: int

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        index, weight = _bilinear(x.to(torch.float64).cpu(), self.lo, self.hi, self.table.shape[0])
        return (self.table.reshape(-1)[index] * weight).sum(-1).to(x.dtype).to(x.device)


def _bilinear(x: torch.Tensor, lo: torch.Tensor, hi: torch.Tensor, points: int):
    """Flat indices ``(..., 4)`` of the grid corners around each state and their bilinear weights."""
    cell = (hi - lo) / (points - 1)
    s = ((x - lo) / cell).clamp(0, points - 1)
    i0 = s.floor().clamp(max=points - 2).long()
    f = s - i0
    corners, weights = [], []
    for dp in (0, 1):
        for dv in (0, 1):
            corners.append((i0[..., 0] + dp) * points + (i0[..., 1] + dv))
            wp = f[..., 0] if dp else 1 - f[..., 0]
            wv = f[..., 1] if dv else 1 - f[..., 1]
            weights.append(wp * wv)
    return torch.stack(corners, -1), torch.stack(weights, -1)


def _check(x: torch.Tensor, u: torch.Tensor | None = None) -> None:
    if not isinstance(x, torch.Tensor):
        raise TypeError(f"state must be a torch.Tensor, got {type(x).__name__}")
    if x.shape[-1:] != (2,):
        raise ValueError(f"state must have last dimension 2 (p, v), got shape {tuple(x.shape)}")
    if u is not None and u.shape != x.shape[:-1] + (1,):
        raise ValueError(f"u must have shape {tuple(x.shape[:-1]) + (1,)}, got {tuple(u.shape)}")
