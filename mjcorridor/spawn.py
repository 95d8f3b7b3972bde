"""Where UAVs start: a hexagonal grid on the first entry disc, in layers behind it.

Numpy only (imports nothing of the package but config), so that CorridorBatch's resets and
the MJCF scene's UAV bodies place UAVs with the same arithmetic and neither imports the other.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from .config import SpawnConfig


@functools.lru_cache(maxsize=64)
def spawn_offsets(radius: float, cfg: SpawnConfig) -> np.ndarray:
    """Hexagonal grid points (M, 2) of pitch cfg.spacing within radius - cfg.margin, nearest
    to the centre first (read-only)."""
    reach = radius - cfg.margin
    if reach < 0:
        raise ValueError(f"corridor radius {radius:g} leaves no room for spawning "
                         f"(SpawnConfig.margin={cfg.margin:g})")
    rows = int(math.ceil(reach / (cfg.spacing * math.sqrt(3) / 2))) + 1
    pts = [((i + 0.5 * (j % 2)) * cfg.spacing, j * cfg.spacing * math.sqrt(3) / 2)
           for j in range(-rows, rows + 1) for i in range(-rows - 1, rows + 2)]
    pts = np.array([p for p in pts if math.hypot(*p) <= reach + 1e-9])
    pts = pts[np.argsort(np.hypot(pts[:, 0], pts[:, 1]), kind="stable")]
    pts.flags.writeable = False
    return pts


def check_capacity(num_uavs: int, radius: float, cfg: SpawnConfig) -> None:
    """Raise ValueError unless `num_uavs` fit on an entry disc of `radius` in at most
    cfg.max_layers layers."""
    per_layer = len(spawn_offsets(radius, cfg))
    capacity = per_layer * cfg.max_layers
    if num_uavs > capacity:
        raise ValueError(
            f"num_uavs={num_uavs} does not fit on the entry disc: at most {capacity} "
            f"UAVs ({per_layer} per layer x {cfg.max_layers} layers, spacing {cfg.spacing:g})")


def spawn_positions(entry_center: np.ndarray, frame: np.ndarray, radius: float, num_uavs: int,
                    cfg: SpawnConfig, rng: np.random.Generator | None = None) -> np.ndarray:
    """(W, N) start positions (W, N, 3) behind W entry discs of the same radius.

    entry_center: (W, 3) disc centres; frame: (W, 3, 3) rows (e_x, e_y, entry normal), the
    grid spanning e_x, e_y and layer L lying cfg.depth + L * cfg.layer_gap along the normal.
    UAV i is in layer i // M (M grid points per layer). rng: the slots within each layer
    are a random permutation per world and layer (one uniform draw of shape
    (W, layers, M), argsorted); None: UAV i takes slot i % M (the scene's fixed layout).
    """
    offsets = spawn_offsets(radius, cfg)
    per_layer = len(offsets)
    worlds = len(entry_center)
    layer = np.arange(num_uavs) // per_layer
    if rng is None:
        slots = np.broadcast_to(np.arange(num_uavs) % per_layer, (worlds, num_uavs))
    else:
        order = np.argsort(rng.random((worlds, layer[-1] + 1, per_layer)), axis=-1)
        slots = order.reshape(worlds, -1)[:, :num_uavs]                   # (W, N)
    depth = cfg.depth + layer * cfg.layer_gap                              # (N,)
    return (entry_center[:, None]
            + depth[None, :, None] * frame[:, None, 2]
            + offsets[slots, :1] * frame[:, None, 0]
            + offsets[slots, 1:] * frame[:, None, 1])
