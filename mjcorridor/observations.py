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

from .config import EnvConfig, ObservationConfig
from .geometry import FloatArray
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


def check_layout(checkpoint_layout: dict, env_config: EnvConfig) -> None:
    """Raise ValueError naming the first field where a checkpoint's observation layout
    differs from what env_config produces."""
    env_layout = layout(env_config.observation)
    for name in sorted(set(checkpoint_layout) | set(env_layout)):
        ours, theirs = checkpoint_layout.get(name), env_layout.get(name)
        if ours != theirs:
            raise ValueError(f"checkpoint was trained with {name}={ours!r}, the env has "
                             f"{theirs!r}")


class Observation(NamedTuple):
    self: NDArray[np.float32]
    neighbors: NDArray[np.float32]
    mask: NDArray[np.int8]

    def as_dict(self) -> dict[str, np.ndarray]:
        return {"self": self.self, "neighbors": self.neighbors, "mask": self.mask}


def shape_weights(cfg: ObservationConfig) -> FloatArray:
    """(6, 5): routes.shape_table rows [cyl, torus, r, l, R, mu] -> the observed
    [one-hot kind (2), r, l or R, mu] scaled to order 1 (l and R never both non-zero)."""
    w = np.zeros((6, 5))
    w[0, 0] = w[1, 1] = 1.0
    w[2, 2] = 1.0 / cfg.radius_scale
    w[3, 3] = 1.0 / cfg.length_scale
    w[4, 3] = 1.0 / cfg.major_scale
    w[5, 4] = 1.0 / (0.5 * np.pi)
    return w


def observe(positions: FloatArray, velocities: FloatArray, flying: NDArray[np.bool_],
            corridor_index: NDArray[np.int64], local: Local, where: Measure,
            shape_table: FloatArray, cfg: ObservationConfig, v_max: float) -> Observation:
    """Build the observations of all UAVs.

    positions, velocities: (B, N, 3) world frame. flying: (B, N). corridor_index: (B, N).
    local/where: the current corridors and the measure of `positions` in them.
    shape_table: (B, K+1, 6) of routes.PackedRoutes.shape_table (for these worlds).
    """
    b, n, _ = positions.shape
    num_corridors = shape_table.shape[1] - 1
    rot_t = np.swapaxes(local.rotation, -1, -2)
    last = corridor_index == num_corridors - 1
    rows = np.arange(b)[:, None]
    nxt = np.where(last | (not cfg.lookahead), num_corridors, corridor_index + 1)
    weights = shape_weights(cfg)
    own = np.empty((b, n, SELF_DIM), dtype=np.float32)
    own[..., 0:3] = where.q / cfg.position_scale
    own[..., 3:6] = np.matmul(velocities[..., None, :], rot_t)[..., 0, :] / v_max
    own[..., 6:11] = shape_table[rows, corridor_index] @ weights
    own[..., 11] = corridor_index == 0
    own[..., 12] = last
    own[..., 13] = where.wall / local.radius
    own[..., 14] = 1.0 - where.progress
    own[..., 15:20] = shape_table[rows, nxt] @ weights

    k = cfg.max_neighbors
    rel = positions[:, None, :, :] - positions[:, :, None, :]          # (B, N, N, 3): j - i
    dist2 = np.einsum("bijk,bijk->bij", rel, rel)                       # (B, N, N)
    seen = flying[:, :, None] & flying[:, None, :] & ~np.eye(n, dtype=bool)
    seen &= dist2 < cfg.sensing_radius**2
    order = np.argsort(np.where(seen, dist2, np.inf), axis=-1, kind="stable")[..., :k]
    m = order.shape[-1]                                                 # min(N, K)
    pair = (order + (np.arange(b * n) * n).reshape(b, n, 1)).reshape(-1)
    mask = seen.reshape(-1)[pair].reshape(b, n, m)
    keep = mask[..., None]
    # padding rows are zeroed here, on the small contiguous arrays, before rotating
    rel_k = np.take(rel.reshape(-1, 3), pair, axis=0).reshape(b, n, m, 3) * keep
    neighbour = (order + (np.arange(b) * n)[:, None, None]).reshape(-1)
    relv_k = (np.take(velocities.reshape(-1, 3), neighbour, axis=0).reshape(b, n, m, 3)
              - velocities[:, :, None]) * keep
    neighbors = np.zeros((b, n, k, TOKEN_DIM), dtype=np.float32)
    neighbors[:, :, :m, 0:3] = np.matmul(rel_k, rot_t) * (1.0 / cfg.sensing_radius)
    neighbors[:, :, :m, 3:6] = np.matmul(relv_k, rot_t) * (1.0 / v_max)
    neighbors[:, :, :m, 6] = (np.sqrt(dist2.reshape(-1)[pair]).reshape(b, n, m) * mask
                              / cfg.sensing_radius)
    full_mask = np.zeros((b, n, k), dtype=np.int8)
    full_mask[:, :, :m] = mask
    return Observation(own, neighbors, full_mask)
