"""What each UAV observes (DESIGN section 6), vectorised over worlds and UAVs.

Own state (``self``, float32 ``(B, N, SELF_DIM)``) in the current corridor's standard
frame; neighbour tokens (``neighbors``, float32 ``(B, N, K, TOKEN_DIM)``) of the other
flying UAVs within the sensing radius, nearest first, in the observer's standard frame;
``mask`` (int8 ``(B, N, K)``) is 1 for a real token and 0 for padding.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .config import ObservationConfig
from .geometry import TORUS, FloatArray
from .routes import Local, Measure

SELF_FIELDS: tuple[tuple[str, int], ...] = (
    ("position", 3),        # standard frame / position_scale
    ("velocity", 3),        # standard frame / v_max
    ("kind", 2),            # one-hot: cylinder, torus
    ("shape", 3),           # [r, l, 0] or [r, R, mu], scaled
    ("route_position", 2),  # [is first corridor, is last corridor]
    ("wall_distance", 1),   # / r, negative inside
    ("remaining", 1),       # 1 - progress along the current corridor
    ("next_kind", 2),       # one-hot of the next corridor, zeros on the last (or no lookahead)
    ("next_shape", 3),      # scaled shape of the next corridor, zeros likewise
)
TOKEN_FIELDS: tuple[tuple[str, int], ...] = (
    ("rel_position", 3),    # neighbour minus observer, observer's standard frame / sensing_radius
    ("rel_velocity", 3),    # likewise / v_max
    ("distance", 1),        # / sensing_radius
)
SELF_DIM = sum(n for _, n in SELF_FIELDS)
TOKEN_DIM = sum(n for _, n in TOKEN_FIELDS)


def layout(cfg: ObservationConfig) -> dict:
    """Everything a trained policy depends on, for checkpoints to compare against an env."""
    return {
        "self_fields": [list(f) for f in SELF_FIELDS],
        "token_fields": [list(f) for f in TOKEN_FIELDS],
        "max_neighbors": cfg.max_neighbors,
        "lookahead": cfg.lookahead,
        "sensing_radius": cfg.sensing_radius,
        "position_scale": cfg.position_scale,
        "radius_scale": cfg.radius_scale,
        "major_scale": cfg.major_scale,
        "length_scale": cfg.length_scale,
    }


class Observation(NamedTuple):
    self: NDArray[np.float32]
    neighbors: NDArray[np.float32]
    mask: NDArray[np.int8]

    def as_dict(self) -> dict[str, np.ndarray]:
        return {"self": self.self, "neighbors": self.neighbors, "mask": self.mask}


def scaled_shape(kind: NDArray[np.int64], shape: FloatArray, cfg: ObservationConfig) -> FloatArray:
    """Scale [r, l|R, mu] (..., 3) to order 1; the second entry by l or R as the kind says."""
    second = np.where(kind == TORUS, shape[..., 1] / cfg.major_scale,
                      shape[..., 1] / cfg.length_scale)
    return np.stack([shape[..., 0] / cfg.radius_scale, second, shape[..., 2] / (0.5 * np.pi)],
                    axis=-1)


def observe(positions: FloatArray, velocities: FloatArray, flying: NDArray[np.bool_],
            corridor_index: NDArray[np.int64], num_corridors: int, local: Local, where: Measure,
            shape: tuple[NDArray[np.int64], FloatArray],
            next_shape: tuple[NDArray[np.int64], FloatArray],
            cfg: ObservationConfig, v_max: float) -> Observation:
    """Build the observations of all UAVs.

    positions, velocities: (B, N, 3) world frame. flying: (B, N). corridor_index: (B, N).
    local/where: the current corridors and the measure of `positions` in them.
    shape/next_shape: (kind, raw shape params) of the current and next corridors.
    """
    b, n, _ = positions.shape
    rot_t = np.swapaxes(local.rotation, -1, -2)
    vel_std = np.matmul(velocities[..., None, :], rot_t)[..., 0, :]
    kind, raw = shape
    last = corridor_index == num_corridors - 1
    has_next = (~last) & cfg.lookahead
    next_kind, next_raw = next_shape
    own = np.concatenate([
        where.q / cfg.position_scale,
        vel_std / v_max,
        np.stack([kind != TORUS, kind == TORUS], axis=-1),
        scaled_shape(kind, raw, cfg),
        np.stack([corridor_index == 0, last], axis=-1),
        (where.wall / local.radius)[..., None],
        (1.0 - where.progress)[..., None],
        np.stack([next_kind != TORUS, next_kind == TORUS], axis=-1) * has_next[..., None],
        scaled_shape(next_kind, next_raw, cfg) * has_next[..., None],
    ], axis=-1).astype(np.float32)

    k = cfg.max_neighbors
    rel = positions[:, None, :, :] - positions[:, :, None, :]          # (B, N, N, 3): j - i
    dist = np.linalg.norm(rel, axis=-1)                                 # (B, N, N)
    seen = flying[:, :, None] & flying[:, None, :] & ~np.eye(n, dtype=bool)
    seen &= dist < cfg.sensing_radius
    key = np.where(seen, dist, np.inf)
    order = np.argsort(key, axis=-1, kind="stable")[..., :k]           # (B, N, min(N, K))
    take = np.take_along_axis
    rel_k = take(rel, order[..., None], axis=2)
    relv_k = take(velocities[:, None, :, :] - velocities[:, :, None, :], order[..., None], axis=2)
    mask = take(seen, order, axis=2)
    tokens = np.concatenate([
        np.matmul(rel_k, rot_t) / cfg.sensing_radius,
        np.matmul(relv_k, rot_t) / v_max,
        take(dist, order, axis=2)[..., None] / cfg.sensing_radius,
    ], axis=-1) * mask[..., None]
    neighbors = np.zeros((b, n, k, TOKEN_DIM), dtype=np.float32)
    full_mask = np.zeros((b, n, k), dtype=np.int8)
    m = order.shape[-1]
    neighbors[:, :, :m] = tokens
    full_mask[:, :, :m] = mask
    return Observation(own, neighbors, full_mask)
