"""A scripted baseline controller that flies from observations alone, and policy loading.

A *policy* (the ``Policy`` protocol) maps a batch of observations (dict of arrays with any
leading dims) to actions in [0, 1]^3: ``policy.act(obs, deterministic=True) -> (..., 3)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from .config import EnvConfig
from .kinematics import acceleration_to_action
from .observations import SELF_SLICES, TOKEN_SLICES, check_layout

# Columns of the own-state vector (observations.SELF_FIELDS); one-wide fields as an index.
POS, VEL = SELF_SLICES["position"], SELF_SLICES["velocity"]
KIND, SHAPE, ROUTE = SELF_SLICES["kind"], SELF_SLICES["shape"], SELF_SLICES["route_position"]
WALL, REMAINING = SELF_SLICES["wall_distance"].start, SELF_SLICES["remaining"].start
NEXT_KIND, NEXT_SHAPE = SELF_SLICES["next_kind"], SELF_SLICES["next_shape"]
REL_POS = TOKEN_SLICES["rel_position"]


@runtime_checkable
class Policy(Protocol):
    """Anything that flies UAVs: ScriptedPolicy, a loaded TransRL policy, your own class.

    ``act`` maps an observation dict ("self" (..., SELF_DIM), "neighbors" (..., K, TOKEN_DIM),
    "mask" (..., K), any leading dims) to actions (..., 3) in [0, 1] (finite; the evaluator
    refuses others); deterministic=False may sample. ``isinstance(x, Policy)`` checks only
    that ``x.act`` exists.
    """

    def act(self, obs: dict[str, np.ndarray], deterministic: bool = True) -> np.ndarray: ...


@dataclass(frozen=True)
class ScriptedGains:
    """Tuning of ScriptedPolicy.

    turn_budget: fraction of a_max spent on the centripetal term v^2/rho in a torus.
    brake: fraction of a_max used to slow down before a tighter corridor.
    lane: the cross-section offset each UAV keeps is clipped to this fraction of r.
    lateral_gain: per-step correction of the offset error (1/time).
    separation: radius within which neighbours push each other apart; push: its gain.
    """

    turn_budget: float = 0.5
    brake: float = 0.5
    lane: float = 0.65
    lateral_gain: float = 0.3
    separation: float = 0.9
    push: float = 0.4


class ScriptedPolicy:
    """Centreline following with a speed profile and neighbour separation.

    In the standard frame of its corridor, each UAV keeps its own lateral offset in the
    tube cross-section (clipped to `lane * r`), flies along the centreline at the highest
    speed that keeps v^2/rho <= turn_budget * a_max in tori and lets it brake to the next
    corridor's limit before the exit, and is pushed away from neighbours closer than
    `separation`.
    """

    def __init__(self, config: EnvConfig | None = None, gains: ScriptedGains | None = None):
        self.config = config or EnvConfig()
        self.gains = gains or ScriptedGains()

    def act(self, obs: dict[str, np.ndarray], deterministic: bool = True) -> np.ndarray:
        s = np.asarray(obs["self"], dtype=np.float64)
        cfg, g = self.config.observation, self.gains
        limits = self.config.limits
        q = s[..., POS] * cfg.position_scale
        v = s[..., VEL] * limits.v_max
        torus = s[..., KIND][..., 1] > 0.5
        radius = s[..., SHAPE][..., 0] * cfg.radius_scale
        major = s[..., SHAPE][..., 1] * cfg.major_scale
        length = s[..., SHAPE][..., 1] * cfg.length_scale
        mu = s[..., SHAPE][..., 2] * 0.5 * np.pi

        rho = np.hypot(q[..., 0], q[..., 1])
        angle = np.arctan2(q[..., 1], q[..., 0])
        zeros = np.zeros_like(angle)
        tangent = np.where(torus[..., None],
                           np.stack([-np.sin(angle), np.cos(angle), zeros], axis=-1),
                           np.array([0.0, 0.0, 1.0]))
        radial = np.stack([np.cos(angle), np.sin(angle), zeros], axis=-1)
        offset = np.where(torus[..., None],
                          (rho - major)[..., None] * radial + q[..., 2:3] * np.array([0, 0, 1.0]),
                          q * np.array([1.0, 1.0, 0.0]))

        turn = g.turn_budget * limits.a_max
        v_here = np.where(torus, np.sqrt(turn * np.maximum(rho, 1e-6)), limits.v_max)
        centre_length = np.where(torus, major * (0.5 * np.pi - mu), length)
        to_exit = s[..., REMAINING] * centre_length
        next_torus = s[..., NEXT_KIND][..., 1] > 0.5
        next_inner = (s[..., NEXT_SHAPE][..., 1] * cfg.major_scale
                      - s[..., NEXT_SHAPE][..., 0] * cfg.radius_scale * g.lane)
        v_next = np.where(next_torus, np.sqrt(turn * np.maximum(next_inner, 1e-6)), limits.v_max)
        v_allow = np.sqrt(v_next**2 + 2.0 * g.brake * limits.a_max * np.maximum(to_exit, 0.0))
        speed = np.minimum(np.minimum(v_here, v_allow), limits.v_max)

        lane = g.lane * radius
        off_norm = np.linalg.norm(offset, axis=-1, keepdims=True)
        target = offset * np.minimum(1.0, lane[..., None] / np.maximum(off_norm, 1e-9))
        desired = speed[..., None] * tangent - g.lateral_gain * (offset - target)
        desired += self._separation(obs, cfg.sensing_radius)
        accel = (desired - v) / limits.dt
        norm = np.linalg.norm(accel, axis=-1, keepdims=True)
        accel *= np.minimum(1.0, limits.a_max / np.maximum(norm, 1e-12))
        return acceleration_to_action(accel, limits.a_max)

    def _separation(self, obs: dict[str, np.ndarray], sensing_radius: float) -> np.ndarray:
        """Velocity (..., 3) away from neighbours closer than gains.separation."""
        g = self.gains
        rel = np.asarray(obs["neighbors"], dtype=np.float64)[..., REL_POS] * sensing_radius
        dist = np.linalg.norm(rel, axis=-1)
        near = (np.asarray(obs["mask"]) > 0) & (dist < g.separation)
        weight = np.where(near, g.push * (g.separation - dist) / g.separation, 0.0)
        return -np.sum(weight[..., None] * rel / np.maximum(dist, 1e-9)[..., None], axis=-2)


def env_config_for(policy: Policy, config: EnvConfig | None = None) -> EnvConfig:
    """The EnvConfig to fly `policy` in: `config` if given, else the config the policy was
    trained with (a loaded checkpoint knows it), else the defaults. A trained policy whose
    observation layout differs from the config's is refused (ValueError naming the field)."""
    config = config or getattr(policy, "env_config", None) or EnvConfig()
    trained = getattr(policy, "layout", None)
    if trained is not None:
        check_layout(trained, config)
    return config


def load_policy(path: str | Path) -> Policy:
    """Rebuild a trained policy from a checkpoint file (see mjcorridor.transrl)."""
    from .transrl import load_policy as load_transrl
    return load_transrl(path)
