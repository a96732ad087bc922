"""The 10-D highway take-over environment, batched over trials in torch.

State layout (the paper's order)::

    0 x_f  1 y_f  2 v_f   front vehicle
    3 x_e  4 y_e  5 v_e  6 theta_e   ego vehicle
    7 x_l  8 y_l  9 v_l   lateral vehicle

Controls are normalised, ``u = (u0, u1)`` in ``[-1, 1]^2``; the physical
acceleration is ``2*u0`` and the physical angular velocity ``2*u1``.
Every function here accepts any leading batch size, device and floating dtype:
it only uses the tensors it is given.
"""

from __future__ import annotations

import math

import torch

from hjcp.core.sampling import uniform_box

STATE_DIM = 10
ACTION_DIM = 2
STATE_NAMES = ("x_f", "y_f", "v_f", "x_e", "y_e", "v_e", "theta_e", "x_l", "y_l", "v_l")
X_F, Y_F, V_F, X_E, Y_E, V_E, THETA_E, X_L, Y_L, V_L = range(STATE_DIM)

ONCOMING_CHOICES = ("front", "lateral")

# Appendix A of the paper: x0 ~ Uniform([a, b]).
INITIAL_LOW = (0.0, 10.0, 0.5, 0.3, 0.0, 0.5, math.pi / 4, 1.6, 5.0, 0.5)
INITIAL_HIGH = (1.0, 15.0, 2.0, 1.7, 5.0, 3.0, 3 * math.pi / 4, 2.0, 10.0, 1.5)

# Training-only reset box: every ego position on the road, and the other two vehicles
# anywhere along the first 20 m, so that close encounters are in the data from the start.
WIDE_LOW = (0.0, 0.0, 0.5, 0.0, 0.0, 0.5, math.pi / 4, 1.6, 0.0, 0.5)
WIDE_HIGH = (1.0, 20.0, 2.0, 2.0, 20.0, 3.0, 3 * math.pi / 4, 2.0, 20.0, 1.5)

# Training-only reset box inside the paper's: its hardest encounter (`hjcp diagnostics timeouts`, docs/training.md). The
# front vehicle starts in pi_nom's path (pi_nom steers to x = 1) and the slow lateral vehicle close ahead of
# the ego, so that it is beside the ego, on the side where the pass goes, when the two meet. Drawn for the
# default oncoming front vehicle.
HARD_LOW = (0.6, 10.0, 0.5, 0.3, 2.5, 0.5, math.pi / 4, 1.6, 5.0, 0.5)
HARD_HIGH = (1.0, 15.0, 2.0, 1.7, 5.0, 3.0, 3 * math.pi / 4, 2.0, 8.0, 1.2)

FEATURE_DIM = 16


def state_features(x: torch.Tensor) -> torch.Tensor:
    """The raw state plus the ego-relative positions of both vehicles and (cos, sin) of the heading.

    The failure margin depends on the state through these differences; handing
    them to the network saves it learning the subtraction.
    """
    theta = x[..., THETA_E]
    extra = torch.stack(
        (
            x[..., X_E] - x[..., X_F],
            x[..., Y_E] - x[..., Y_F],
            x[..., X_E] - x[..., X_L],
            x[..., Y_E] - x[..., Y_L],
            torch.cos(theta),
            torch.sin(theta),
        ),
        dim=-1,
    )
    return torch.cat((x, extra), dim=-1)


class Highway:
    """Triple-vehicle highway take-over task (paper Appendix A); an ``hjcp.systems.Env``.

    Parameters
    ----------
    oncoming:
        Which of the two other vehicles drives towards the ego.
        ``"front"`` (default) follows the public code the paper builds on: the
        front vehicle comes towards the ego and the lateral one drives the same
        way as the ego. ``"lateral"`` follows the paper's prose, where the
        lateral vehicle is the oncoming one.
    dt, horizon, goal_y, collision_radius, road:
        Time step, the trial length in steps, the ``y_e`` that counts as a
        success, the distance below which two vehicles collide, and the road's
        ``(x_min, x_max)``.
    """

    name = "highway"
    state_dim = STATE_DIM
    action_dim = ACTION_DIM
    state_names = STATE_NAMES
    feature_dim = FEATURE_DIM

    def __init__(
        self,
        oncoming: str = "front",
        *,
        dt: float = 0.1,
        horizon: int = 200,
        goal_y: float = 20.0,
        collision_radius: float = 0.5,
        road: tuple[float, float] = (0.0, 2.0),
    ):
        if oncoming not in ONCOMING_CHOICES:
            raise ValueError(f"oncoming must be one of {ONCOMING_CHOICES}, got {oncoming!r}")
        if not dt > 0:
            raise ValueError(f"dt must be positive, got {dt!r}")
        if int(horizon) != horizon or horizon < 1:
            raise ValueError(f"horizon must be a positive integer, got {horizon!r}")
        self.oncoming = oncoming
        self.dt = float(dt)
        self.horizon = int(horizon)
        self.goal_y = float(goal_y)
        self.collision_radius = float(collision_radius)
        self.road = (float(road[0]), float(road[1]))
        # Sign of dy/dt for the front and lateral vehicles.
        self._front_dir = -1.0 if oncoming == "front" else 1.0
        self._lateral_dir = 1.0 if oncoming == "front" else -1.0

    def options(self) -> dict:
        """Constructor arguments; ``Highway(**env.options())`` rebuilds it."""
        return {
            "oncoming": self.oncoming,
            "dt": self.dt,
            "horizon": self.horizon,
            "goal_y": self.goal_y,
            "collision_radius": self.collision_radius,
            "road": list(self.road),
        }

    def __repr__(self) -> str:
        return f"Highway(oncoming={self.oncoming!r})"

    def sample_initial(
        self, n: int, *, generator: torch.Generator, dtype: torch.dtype = torch.float32
    ) -> torch.Tensor:
        """``n`` initial states drawn uniformly from the paper's box, on the generator's device."""
        return uniform_box(INITIAL_LOW, INITIAL_HIGH, n, generator, dtype)

    def training_reset(self, n: int, *, generator: torch.Generator) -> torch.Tensor:
        """``n`` states drawn uniformly from ``WIDE_LOW..WIDE_HIGH``, on the generator's device."""
        return uniform_box(WIDE_LOW, WIDE_HIGH, n, generator)

    def hard_reset(self, n: int, *, generator: torch.Generator) -> torch.Tensor:
        """``n`` states drawn uniformly from ``HARD_LOW..HARD_HIGH``, the paper's box narrowed to the encounter
        that separates good members from bad ones, on the generator's device."""
        return uniform_box(HARD_LOW, HARD_HIGH, n, generator)

    def nominal_action(self, x: torch.Tensor) -> torch.Tensor:
        """pi_nom(x): ``nominal_action`` below."""
        return nominal_action(x)

    def features(self, x: torch.Tensor) -> torch.Tensor:
        return state_features(x)

    def step(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """One explicit-Euler step; returns a new tensor.

        Every right-hand side uses the state before the step. ``u`` is clamped
        to ``[-1, 1]^2`` first: that box is the control set, and the clamp is
        a no-op for the nominal controller and for tanh actors.
        """
        _check_state(x)
        if u.shape != x.shape[:-1] + (ACTION_DIM,):
            raise ValueError(f"u must have shape {tuple(x.shape[:-1]) + (ACTION_DIM,)}, got {tuple(u.shape)}")
        u = u.clamp(-1.0, 1.0)
        dt = self.dt
        v_e = x[..., V_E]
        theta = x[..., THETA_E]
        nxt = x.clone()
        nxt[..., Y_F] += self._front_dir * dt * x[..., V_F]
        nxt[..., X_E] += dt * v_e * torch.cos(theta)
        nxt[..., Y_E] += dt * v_e * torch.sin(theta)
        nxt[..., V_E] += dt * 2.0 * u[..., 0]
        nxt[..., THETA_E] += dt * 2.0 * u[..., 1]
        nxt[..., Y_L] += self._lateral_dir * dt * x[..., V_L]
        return nxt

    def progress(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """The ego's forward speed ``v_e sin(theta_e)`` one step after control ``u``; differentiable in ``u``.

        The task's progress towards the goal, for breaking ties in pi_safe's
        training objective where every control is equally safe.
        """
        u = u.clamp(-1.0, 1.0)
        v = x[..., V_E] + self.dt * 2.0 * u[..., 0]
        theta = x[..., THETA_E] + self.dt * 2.0 * u[..., 1]
        return v * torch.sin(theta)

    def margin(self, x: torch.Tensor) -> torch.Tensor:
        """The failure margin h(x); the failure set is ``h <= 0``."""
        _check_state(x)
        r = self.collision_radius
        x_e, y_e = x[..., X_E], x[..., Y_E]
        d_front = torch.hypot(x_e - x[..., X_F], y_e - x[..., Y_F]) - r
        d_lateral = torch.hypot(x_e - x[..., X_L], y_e - x[..., Y_L]) - r
        left = x_e - self.road[0]
        right = self.road[1] - x_e
        closest = torch.minimum(torch.minimum(d_front, d_lateral), torch.minimum(left, right))
        return 10.0 * closest

    def is_failure(self, x: torch.Tensor) -> torch.Tensor:
        return self.margin(x) <= 0

    def reached_goal(self, x: torch.Tensor) -> torch.Tensor:
        """``y_e >= goal_y``; a success when no failure came first."""
        _check_state(x)
        return x[..., Y_E] >= self.goal_y


def _check_state(x: torch.Tensor) -> None:
    if not isinstance(x, torch.Tensor):
        raise TypeError(f"state must be a torch.Tensor, got {type(x).__name__}")
    if x.shape[-1:] != (STATE_DIM,):
        raise ValueError(f"state must have last dimension {STATE_DIM}, got shape {tuple(x.shape)}")


# -- pi_nom, the hand-designed nominal controller: drives forward, ignores the other vehicles ----------

def wrap_angle(a: torch.Tensor) -> torch.Tensor:
    """Wrap angles to ``[-pi, pi)``."""
    return torch.remainder(a + math.pi, 2 * math.pi) - math.pi


def nominal_action(x: torch.Tensor) -> torch.Tensor:
    """pi_nom(x), batched over the leading dimensions.

    Returns the normalised control ``(u0, u1)`` in ``[-1, 1]^2``: ``u0`` is the
    acceleration command and ``u1`` the steering (angular velocity) command;
    the environment multiplies both by 2. Positive ``u1`` turns left
    (``theta_e`` grows, towards ``-x``).

    The rules, in order:

    1. heading error ``e = wrap(pi/2 - (theta_e mod 2 pi))``; steer
       ``clip(0.5 e, -0.5, 0.5)``, at least 0.5 when ``theta_e < pi/4`` and at
       most -0.5 when ``theta_e > 3 pi/4``;
    2. near the left edge (``x_e < 0.2``) steer at most -0.8, near the right
       edge (``x_e > 1.8``) at least 0.8, else pull towards the centre:
       ``clip(steer - 0.2 (1 - x_e), -0.5, 0.5)``;
    3. speed: 0.8 when ``v_e < 0.5`` and aligned (``|e| < 0.3``), -0.5 when
       ``v_e > 3``, else when not aligned -0.3 (``v_e > 1``) or 0.1, else
       ``clip(0.5 (2 - v_e), -0.5, 0.5)``;
    4. within 0.3 of either edge the acceleration is capped at 0.2;
    5. both outputs are clipped to ``[-1, 1]``.
    """
    x_e = x[..., X_E]
    v_e = x[..., V_E]
    theta = x[..., THETA_E]
    e = wrap_angle(math.pi / 2 - torch.remainder(theta, 2 * math.pi))

    steer = (0.5 * e).clamp(-0.5, 0.5)
    steer = torch.where(theta < math.pi / 4, steer.clamp(min=0.5), steer)
    steer = torch.where(theta > 3 * math.pi / 4, steer.clamp(max=-0.5), steer)

    centred = (steer - 0.2 * (1.0 - x_e)).clamp(-0.5, 0.5)
    steer = torch.where(
        x_e < 0.2, steer.clamp(max=-0.8), torch.where(x_e > 1.8, steer.clamp(min=0.8), centred)
    )

    aligned = e.abs() < 0.3
    cruise = (0.5 * (2.0 - v_e)).clamp(-0.5, 0.5)
    misaligned = torch.where(v_e > 1.0, torch.full_like(v_e, -0.3), torch.full_like(v_e, 0.1))
    accel = torch.where(
        (v_e < 0.5) & aligned,
        torch.full_like(v_e, 0.8),
        torch.where(v_e > 3.0, torch.full_like(v_e, -0.5), torch.where(aligned, cruise, misaligned)),
    )
    near_edge = (x_e < 0.3) | (x_e > 1.7)
    accel = torch.where(near_edge, accel.clamp(max=0.2), accel)

    return torch.stack((accel, steer), dim=-1).clamp(-1.0, 1.0)
