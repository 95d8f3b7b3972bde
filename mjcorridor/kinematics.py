"""The paper's point-mass model, eqs. (1)-(2) and (13), batched over any leading axes.

v' = v + a dt, scaled back *to* v_max when longer; c' = c + (v + v') / 2 dt.
"""

from __future__ import annotations

import numpy as np

from .config import Limits
from .geometry import FloatArray, dot


def action_to_acceleration(actions: FloatArray, a_max: float) -> FloatArray:
    """Map actions in [0, 1]^3 to a standard-frame acceleration, eq. (13).

    rho = a0 * a_max, theta = a1 * pi (polar), phi = (2 a2 - 1) * pi (azimuth).
    """
    rho = actions[..., 0] * a_max
    theta = actions[..., 1] * np.pi
    phi = (2.0 * actions[..., 2] - 1.0) * np.pi
    planar = rho * np.sin(theta)
    accel = np.empty(np.shape(actions))
    accel[..., 0] = planar * np.cos(phi)
    accel[..., 1] = planar * np.sin(phi)
    accel[..., 2] = rho * np.cos(theta)
    return accel


def acceleration_to_action(accel: FloatArray, a_max: float) -> FloatArray:
    """Inverse of `action_to_acceleration` (magnitudes above a_max are clipped)."""
    rho = np.linalg.norm(accel, axis=-1)
    theta = np.arccos(np.clip(accel[..., 2] / np.maximum(rho, 1e-12), -1.0, 1.0))
    phi = np.arctan2(accel[..., 1], accel[..., 0])
    return np.stack([np.minimum(rho / a_max, 1.0), theta / np.pi, (phi / np.pi + 1.0) / 2.0],
                    axis=-1)


def limit_speed(v: FloatArray, v_max: float) -> FloatArray:
    """Scale velocities longer than v_max to exactly v_max."""
    speed = np.sqrt(dot(v, v))[..., None]
    return np.where(speed > v_max, v * (v_max / np.maximum(speed, 1e-300)), v)


def commanded_acceleration(v: FloatArray, a: FloatArray, limits: Limits) -> FloatArray:
    """The acceleration that takes v to limit_speed(v + a dt) in one step (never longer than a)."""
    return (limit_speed(v + a * limits.dt, limits.v_max) - v) / limits.dt


def integrate(c: FloatArray, v: FloatArray, a: FloatArray,
              limits: Limits) -> tuple[FloatArray, FloatArray]:
    """One step of eqs. (1)-(2): returns (c', v')."""
    v_next = limit_speed(v + a * limits.dt, limits.v_max)
    return c + 0.5 * (v + v_next) * limits.dt, v_next


class KinematicBackend:
    """Backend of CorridorBatch for kinematic mode: one straight segment per env step."""

    substeps = 1

    def __init__(self, limits: Limits):
        self.limits = limits

    def reset_worlds(self, worlds: np.ndarray, positions: FloatArray,
                     velocities: FloatArray) -> None:
        """Nothing to do: the state lives in CorridorBatch's arrays."""

    def park(self, ended: np.ndarray) -> None:
        """Nothing to do: ended UAVs are simply not moved or checked."""

    def launch(self, worlds: np.ndarray, uavs: np.ndarray, positions: FloatArray) -> None:
        """Nothing to do: a departing UAV's state is CorridorBatch's arrays."""

    def advance(self, positions: FloatArray, velocities: FloatArray, accel: FloatArray,
                flying: np.ndarray) -> tuple[FloatArray, FloatArray, None]:
        """Move flying UAVs one env step. Returns (path (S+1, B, N, 3), v', contacts=None)."""
        c1, v1 = integrate(positions, velocities, accel, self.limits)
        c1 = np.where(flying[..., None], c1, positions)
        v1 = np.where(flying[..., None], v1, velocities)
        return np.stack([positions, c1]), v1, None
