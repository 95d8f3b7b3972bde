"""Per-step events (DESIGN section 5): swept collisions, breaches, exit crossings.

Evaluated on a path of positions (one segment in kinematic mode, one per substep in
physics mode), vectorised over worlds, UAVs and UAV pairs. A UAV that ends on a segment
is out of the airspace for the later segments of the step.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .geometry import FloatArray, segment_crosses_disc
from .routes import Local, PackedRoutes, measure

BoolArray = NDArray[np.bool_]


class StepEvents(NamedTuple):
    """Events of one env step, (B, N) unless noted."""

    collided: BoolArray
    breached: BoolArray
    arrived: BoolArray
    exits: NDArray[np.int64]          # intermediate exit discs crossed this step
    partners: NDArray[np.int64]       # UAVs this one collided with this step
    pairs: NDArray[np.int64]          # (B,) colliding pairs in the world this step
    corridor_index: NDArray[np.int64]  # after the step


def swept_close_pairs(p0: FloatArray, p1: FloatArray, d_safe: float) -> BoolArray:
    """(B, N, N): UAVs i and j moving straight from p0 to p1 come closer than d_safe."""
    d0 = p0[:, :, None, :] - p0[:, None, :, :]
    dd = (p1[:, :, None, :] - p1[:, None, :, :]) - d0
    dd2 = np.sum(dd * dd, axis=-1)
    t = np.clip(-np.sum(d0 * dd, axis=-1) / np.where(dd2 > 0, dd2, 1.0), 0.0, 1.0)
    closest = d0 + t[..., None] * dd
    return np.sum(closest * closest, axis=-1) < d_safe * d_safe


def detect(path: FloatArray, corridor_index: NDArray[np.int64], flying: BoolArray,
           routes: PackedRoutes, d_safe: float, contacts: BoolArray | None = None,
           local: Local | None = None) -> StepEvents:
    """Events of the UAVs in `flying` along `path` (S+1, B, N, 3).

    contacts: optional (S, B, N, N) pair contacts reported by a physics engine per substep;
    they count as collisions in addition to the swept check.
    local: routes.local(corridor_index), if the caller has it already.
    """
    n = path.shape[2]
    last = routes.num_corridors - 1
    alive = flying.copy()
    index = corridor_index.copy()
    collided = np.zeros_like(flying)
    breached = np.zeros_like(flying)
    arrived = np.zeros_like(flying)
    exits = np.zeros(flying.shape, dtype=np.int64)
    close_any = np.zeros(flying.shape + (n,), dtype=bool)
    off_diagonal = ~np.eye(n, dtype=bool)
    if local is None:
        local = routes.local(index)
    for s in range(path.shape[0] - 1):
        p0, p1 = path[s], path[s + 1]
        close = swept_close_pairs(p0, p1, d_safe)
        if contacts is not None:
            close |= contacts[s]
        close &= alive[:, :, None] & alive[:, None, :] & off_diagonal
        hit = close.any(axis=-1)
        crossed = alive & ~hit & segment_crosses_disc(p0, p1, local.exit_center,
                                                      local.exit_normal, local.radius)
        out = alive & ~hit & ~crossed & ~measure(local, p1).inside
        final = crossed & (index == last)
        moved_on = crossed & ~final
        close_any |= close
        collided |= hit
        breached |= out
        arrived |= final
        exits += moved_on
        if moved_on.any():
            index = index + moved_on
            local = routes.local(index)
        alive &= ~(hit | out | final)
    partners = close_any.sum(axis=-1)
    return StepEvents(collided, breached, arrived, exits, partners,
                      partners.sum(axis=-1) // 2, index)
