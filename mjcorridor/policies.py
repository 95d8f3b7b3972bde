"""A scripted baseline controller that flies from observations alone, and policy loading.

A *policy* (the ``Policy`` protocol) maps a batch of observations (dict of arrays with any
leading dims) to actions in [0, 1]^3: ``policy.act(obs, deterministic=True) -> (..., 3)``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from .config import EnvConfig, TrafficConfig
from .kinematics import acceleration_to_action, limit_speed
from .observations import (
    SELF_SLICES,
    TOKEN_DIM,
    TOKEN_SLICES,
    check_layout,
    check_observation,
)

# Columns of the own-state vector (observations.SELF_FIELDS); one-wide fields as an index.
POS, VEL = SELF_SLICES["position"], SELF_SLICES["velocity"]
KIND, SHAPE, ROUTE = SELF_SLICES["kind"], SELF_SLICES["shape"], SELF_SLICES["route_position"]
WALL, REMAINING = SELF_SLICES["wall_distance"].start, SELF_SLICES["remaining"].start
NEXT_KIND, NEXT_SHAPE = SELF_SLICES["next_kind"], SELF_SLICES["next_shape"]
REL_POS, REL_VEL, TYPE = (TOKEN_SLICES["rel_position"], TOKEN_SLICES["rel_velocity"],
                          TOKEN_SLICES["type"])
UAV_TYPE = 0
"""Column of the UAV flag within the token's type one-hot (then static, mobile obstacle)."""


def _sphere_directions() -> np.ndarray:
    """(26, 3) unit vectors towards the faces, edges and corners of a cube."""
    grid = np.stack(np.meshgrid([-1.0, 0.0, 1.0], [-1.0, 0.0, 1.0], [-1.0, 0.0, 1.0],
                                indexing="ij"), axis=-1).reshape(-1, 3)
    grid = grid[np.any(grid != 0.0, axis=1)]
    return grid / np.linalg.norm(grid, axis=1, keepdims=True)


DIRECTIONS = _sphere_directions()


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

    The other gains steer round obstacles, and act only where the tokens carry type flags
    (ObservationConfig.token_types): without them the policy flies on the rules above alone,
    exactly as before obstacles existed. Each step, every token is predicted straight at
    its observed velocity (relative velocity + own velocity) for avoid_horizon steps, and
    the UAV along its corridor at its current along-track speed and cross-section offset
    (round the torus axis in a torus). Where that nominal path passes an obstacle token
    closer than the obstacle clearance (d_safe + ObstacleConfig.radius + obstacle_margin,
    from the policy's config), the UAV takes, instead of its nominal acceleration a0, the
    candidate a (a0, zero, and 26 directions x avoid_magnitudes x a_max) of least cost

        |a - a0|^2 / a_max^2 + obstacle_weight * sum_obstacles ((clear - d) / clear)^2
          + uav_weight * sum_UAVs ((clear_uav - d) / clear_uav)^2 + wall_weight * (w / r)^2

    where a candidate moves the UAV off its nominal path by the displacement of a - a0 held
    for avoid_hold steps, d is its closest approach to a token over the horizon (terms only
    where d < the clearance), and w how far the path comes outside r - wall_margin of the
    corridor's centreline. Relative velocity makes a mobile obstacle (0.5 to 2.0, faster
    than a UAV) count where it will be, not where it is.
    """

    turn_budget: float = 0.5
    brake: float = 0.5
    lane: float = 0.65
    lateral_gain: float = 0.3
    separation: float = 0.9
    push: float = 0.4
    obstacle_margin: float = 0.4
    """Miss distance wanted beyond the hit distance d_safe + ObstacleConfig.radius."""
    avoid_horizon: int = 4
    """Prediction horizon of the avoidance (env steps)."""
    avoid_hold: int = 2
    """Steps a candidate acceleration is assumed held (the policy replans every step)."""
    avoid_magnitudes: tuple[float, ...] = (0.5, 1.0)
    """Magnitudes of the 26 candidate directions, as fractions of a_max."""
    obstacle_weight: float = 30.0
    """Weight of an obstacle's clearance shortfall (the deviation from a0 weighs 1)."""
    uav_margin: float = 0.2
    """Miss distance wanted from UAV tokens beyond d_safe during a dodge."""
    uav_weight: float = 10.0
    """Weight of a UAV's clearance shortfall during a dodge."""
    wall_margin: float = 0.35
    """A dodge keeps the predicted path this far inside the wall."""
    wall_weight: float = 30.0
    """Weight of the predicted overshoot past r - wall_margin, as a fraction of r."""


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
        check_observation(obs, "ScriptedPolicy.act")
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
        if np.shape(obs["neighbors"])[-1] > TOKEN_DIM:      # type flags: obstacles are told
            accel = self._avoid(obs, q, v, accel, torus, radius, major)
        return acceleration_to_action(accel, limits.a_max)

    def _avoid(self, obs: dict[str, np.ndarray], q: np.ndarray, v: np.ndarray,
               accel: np.ndarray, torus: np.ndarray, radius: np.ndarray, major: np.ndarray
               ) -> np.ndarray:
        """accel (..., 3) with the least-cost candidate (see ScriptedGains) in place of the
        nominal acceleration of each UAV whose nominal path comes within the obstacle
        clearance of an obstacle token. q, v: own position and velocity (standard frame);
        torus, radius, major: the current corridor's kind and shape."""
        g, cfg, limits = self.gains, self.config.observation, self.config.limits
        tokens = np.asarray(obs["neighbors"], dtype=np.float64)
        real = np.asarray(obs["mask"]) > 0
        obstacle = real & (tokens[..., TYPE][..., UAV_TYPE] < 0.5)
        if not obstacle.any():
            return accel
        lead = len(accel.shape) - 1
        out = accel.reshape(-1, 3).copy()
        rows = np.flatnonzero(obstacle.reshape(out.shape[0], -1).any(axis=-1))

        def pick(a: np.ndarray) -> np.ndarray:        # the rows of the UAVs that see one
            return a.reshape((-1,) + a.shape[lead:])[rows]

        a_nom, v0, q0 = pick(accel), pick(v), pick(q)
        is_torus, r, big = pick(torus), pick(radius), pick(major)
        ob = pick(obstacle)
        uav = pick(real) & ~ob
        times = np.arange(g.avoid_horizon + 1) * limits.dt
        others = (q0[:, None, None] + pick(tokens[..., REL_POS])[:, :, None] * cfg.sensing_radius
                  + (pick(tokens[..., REL_VEL]) * limits.v_max + v0[:, None])[:, :, None]
                  * times[:, None])                                       # (R, K, H+1, 3)
        own = _nominal(q0, v0, is_torus, times)                           # (R, H+1, 3)
        hit = limits.d_safe + self.config.obstacles.radius
        clear_ob, clear_uav = hit + g.obstacle_margin, limits.d_safe + g.uav_margin
        miss = _closest(others - own[:, None])                           # (R, K)
        threat = np.flatnonzero((ob & (miss < clear_ob)).any(axis=-1))
        if not len(threat):
            return accel
        rows, a_nom, v0, own, others = (rows[threat], a_nom[threat], v0[threat], own[threat],
                                        others[threat])
        ob, uav = ob[threat, None], uav[threat, None]                    # (T, 1, K)
        is_torus, r, big = is_torus[threat, None, None], r[threat, None], big[threat, None, None]
        a_max = limits.a_max
        fixed = np.concatenate([np.zeros((1, 3)), *(m * a_max * DIRECTIONS
                                                    for m in g.avoid_magnitudes)])
        cand = np.concatenate([a_nom[:, None], np.broadcast_to(
            fixed, (len(rows),) + fixed.shape)], axis=1)                  # (T, C, 3)
        path = own[:, None] + self._deviation(v0[:, None], cand - a_nom[:, None])
        miss = _closest(others[:, None] - path[:, :, None])              # (T, C, K)
        short_ob = np.where(ob, np.maximum(clear_ob - miss, 0.0) / clear_ob, 0.0)
        short_uav = np.where(uav, np.maximum(clear_uav - miss, 0.0) / clear_uav, 0.0)
        e = _offset(path, is_torus, big)                                 # (T, C, H+1)
        over = np.max(np.maximum(e - (r[..., None] - g.wall_margin), 0.0), axis=-1) / r
        cost = (np.sum((cand - a_nom[:, None]) ** 2, axis=-1) / a_max**2
                + g.obstacle_weight * np.sum(short_ob**2, axis=-1)
                + g.uav_weight * np.sum(short_uav**2, axis=-1) + g.wall_weight * over**2)
        out[rows] = cand[np.arange(len(rows)), np.argmin(cost, axis=-1)]
        return out.reshape(accel.shape)

    def _deviation(self, v: np.ndarray, da: np.ndarray) -> np.ndarray:
        """(..., H+1, 3) displacement, relative to flying on at velocity v (..., 3), of
        adding acceleration da (..., 3) for avoid_hold steps (speed limit included)."""
        g, limits = self.gains, self.config.limits
        held = np.minimum(np.arange(g.avoid_horizon + 1), g.avoid_hold) * limits.dt
        dv = limit_speed(v[..., None, :] + da[..., None, :] * held[:, None], limits.v_max)
        dv -= v[..., None, :]                                           # (..., H+1, 3)
        mid = 0.5 * (dv[..., 1:, :] + dv[..., :-1, :]) * limits.dt
        return np.concatenate([np.zeros_like(dv[..., :1, :]), np.cumsum(mid, axis=-2)],
                              axis=-2)

    def _separation(self, obs: dict[str, np.ndarray], sensing_radius: float) -> np.ndarray:
        """Velocity (..., 3) away from neighbours closer than gains.separation."""
        g = self.gains
        rel = np.asarray(obs["neighbors"], dtype=np.float64)[..., REL_POS] * sensing_radius
        dist = np.linalg.norm(rel, axis=-1)
        near = (np.asarray(obs["mask"]) > 0) & (dist < g.separation)
        weight = np.where(near, g.push * (g.separation - dist) / g.separation, 0.0)
        return -np.sum(weight[..., None] * rel / np.maximum(dist, 1e-9)[..., None], axis=-2)


def _nominal(q: np.ndarray, v: np.ndarray, torus: np.ndarray, times: np.ndarray
             ) -> np.ndarray:
    """(R, H+1, 3) standard-frame positions at `times` (H+1,) of UAVs at q (R, 3) that keep
    their along-track speed (the part of v (R, 3) along the corridor) at their cross-section
    offset: up the z axis of a cylinder, round the z axis of a torus."""
    ring = np.maximum(np.hypot(q[:, 0], q[:, 1]), 1e-9)
    tangent_speed = (q[:, 0] * v[:, 1] - q[:, 1] * v[:, 0]) / ring
    angle = (tangent_speed / ring)[:, None] * times
    c, s = np.cos(angle), np.sin(angle)
    round_axis = np.stack([c * q[:, :1] - s * q[:, 1:2], s * q[:, :1] + c * q[:, 1:2],
                           np.broadcast_to(q[:, 2:3], angle.shape)], axis=-1)
    straight = q[:, None] + (v[:, 2:3] * times)[..., None] * np.array([0.0, 0.0, 1.0])
    return np.where(torus[:, None, None], round_axis, straight)


def _closest(gap: np.ndarray) -> np.ndarray:
    """(...): the least distance to zero of the piecewise-linear path gap (..., H+1, 3)."""
    start, step = gap[..., :-1, :], np.diff(gap, axis=-2)
    step2 = np.sum(step * step, axis=-1)
    t = np.clip(-np.sum(start * step, axis=-1) / np.where(step2 > 0, step2, 1.0), 0.0, 1.0)
    closest = start + t[..., None] * step
    return np.sqrt(np.min(np.sum(closest * closest, axis=-1), axis=-1))


def _offset(q: np.ndarray, torus: np.ndarray, major: np.ndarray) -> np.ndarray:
    """(...): distance of standard-frame points q (..., 3) from the corridor's centreline
    (the z axis of a cylinder, the circle of radius `major` in the xy plane of a torus)."""
    ring = np.hypot(q[..., 0], q[..., 1])
    return np.where(torus, np.hypot(ring - major, q[..., 2]), ring)


def env_config_for(policy: Policy, config: EnvConfig | None = None) -> EnvConfig:
    """The EnvConfig to fly `policy` in: `config` if given, else the config the policy was
    trained with (a loaded checkpoint knows it) with the default traffic (a policy trained
    on a stream flies the paper's episodes unless `config` asks for traffic), else the
    defaults. A trained policy flies a `config` without obstacles in its own observation
    settings (what it sees there is its own choice: the token budget, type flags and
    scales it was trained with replace the config's); a config with obstacles keeps its
    observation (its token budget and obstacle slots), and a trained policy whose layout
    differs from it is refused (ValueError naming the field). So a policy of
    ``ObservationConfig.unified()`` flies every scenario (docs/design.md section 5)."""
    trained = getattr(policy, "env_config", None)
    if config is None:
        config = replace(trained, traffic=TrafficConfig()) if trained else EnvConfig()
    elif trained is not None and not config.obstacles.count:
        config = replace(config, observation=trained.observation)
    trained = getattr(policy, "layout", None)
    if trained is not None:
        check_layout(trained, config)
    return config


def load_policy(path: str | Path) -> Policy:
    """Rebuild a trained policy from a checkpoint file, or from the name of a shipped one
    ("transrl-4", "transrl-obstacles": mjcorridor.shipped, from any directory); see
    mjcorridor.transrl."""
    from .transrl import load_policy as load_transrl
    return load_transrl(path)
