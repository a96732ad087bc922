"""A slice of the learned values through one scene: the ego moved over a grid of road positions, everything
else held, and at each grid state a member's V, its calibrated V - q_hat and the rollout value V* of its own
pi_safe (``hjcp.safety.calibration.safe_return``), whose zero level is the boundary of the set from which
pi_safe stays safe."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch


@dataclass(frozen=True)
class ValueSlice:
    """Values on the grid ``y`` (rows) x ``x`` (columns) of ego positions; ``value``, ``released`` (V - q_hat) and
    ``rollout`` (V*) are ``(members, len(y), len(x))``; ``margin`` is h at each grid state."""

    scene: np.ndarray
    x: np.ndarray
    y: np.ndarray
    seeds: tuple[int, ...]
    q_hat: tuple[float, ...]
    value: np.ndarray
    released: np.ndarray
    rollout: np.ndarray
    margin: np.ndarray


def ego_grid(env, scene: torch.Tensor, x_values: np.ndarray, y_values: np.ndarray) -> torch.Tensor:
    """``scene`` with the ego at every (x, y) of the grid, row-major over ``y`` then ``x``."""
    from hjcp.systems.highway import X_E, Y_E

    yy, xx = np.meshgrid(y_values, x_values, indexing="ij")
    states = scene.reshape(1, -1).repeat(yy.size, 1).clone()
    states[:, X_E] = torch.as_tensor(xx.ravel(), dtype=scene.dtype, device=scene.device)
    states[:, Y_E] = torch.as_tensor(yy.ravel(), dtype=scene.dtype, device=scene.device)
    return states


@torch.inference_mode()
def value_slice(env, members: dict, q_hat: dict, scene: torch.Tensor, *, x_values: np.ndarray,
                y_values: np.ndarray, horizon: int | None = None) -> ValueSlice:
    """Each member's V, V - q_hat and V* over the ego grid through ``scene``."""
    from hjcp.safety.calibration import safe_return

    states = ego_grid(env, scene, x_values, y_values)
    shape = (len(y_values), len(x_values))
    seeds = tuple(sorted(members))
    value = np.stack([members[s].value(states).double().cpu().numpy().reshape(shape) for s in seeds])
    rollout = np.stack([safe_return(env, members[s], states, members[s].gamma, horizon).double().cpu().numpy()
                        .reshape(shape) for s in seeds])
    qs = tuple(float(q_hat[s]) for s in seeds)
    return ValueSlice(scene=scene.double().cpu().numpy(), x=np.asarray(x_values), y=np.asarray(y_values),
                      seeds=seeds, q_hat=qs, value=value, released=value - np.asarray(qs)[:, None, None],
                      rollout=rollout, margin=env.margin(states).double().cpu().numpy().reshape(shape))
