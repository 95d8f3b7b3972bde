"""Per-step events (DESIGN section 5): swept collisions, breaches, exit crossings.

Evaluated on a path of positions (one segment in kinematic mode, one per substep in
physics mode), vectorised over worlds, UAVs and UAV pairs. A UAV that ends on a segment
is out of the airspace for the later segments of the step.
"""

from __future__ import annotations

import functools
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


@functools.lru_cache(maxsize=32)
def pair_indices(n: int) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
    """The N(N-1)/2 unordered UAV pairs (i < j) and their (P, N) incidence matrix."""
    first, second = np.triu_indices(n, 1)
    incidence = np.zeros((len(first), n), dtype=np.int64)
    incidence[np.arange(len(first)), first] = 1
    incidence[np.arange(len(first)), second] = 1
    return first, second, incidence


def swept_close_pairs(p0: FloatArray, p1: FloatArray, d_safe: float, first: NDArray[np.int64],
                      second: NDArray[np.int64]) -> BoolArray:
    """(B, P): pair (first[p], second[p]) moving straight from p0 to p1 (B, N, 3) comes
    closer than d_safe at some time of the segment."""
    d0 = p0[:, first] - p0[:, second]
    dd = (p1[:, first] - p1[:, second]) - d0
    dd2 = np.einsum("bpk,bpk->bp", dd, dd)
    t = np.clip(np.einsum("bpk,bpk->bp", d0, dd) / np.where(dd2 > 0, -dd2, -1.0), 0.0, 1.0)
    closest = d0 + t[..., None] * dd
    return np.einsum("bpk,bpk->bp", closest, closest) < d_safe * d_safe


def detect(path: FloatArray, corridor_index: NDArray[np.int64], flying: BoolArray,
           routes: PackedRoutes, d_safe: float, contacts: BoolArray | None = None,
           local: Local | None = None) -> StepEvents:
    """Events of the UAVs in `flying` along `path` (S+1, B, N, 3).

    contacts: optional (S, B, N, N) pair contacts reported by a physics engine per substep;
    they count as collisions in addition to the swept check.
    local: routes.local(corridor_index), if the caller has it already.
    """
    first, second, incidence = pair_indices(path.shape[2])
    last = routes.num_corridors - 1
    alive = flying.copy()
    index = corridor_index.copy()
    collided = np.zeros_like(flying)
    breached = np.zeros_like(flying)
    arrived = np.zeros_like(flying)
    exits = np.zeros(flying.shape, dtype=np.int64)
    close_any = np.zeros((flying.shape[0], len(first)), dtype=bool)
    if local is None:
        local = routes.local(index)
    for s in range(path.shape[0] - 1):
        p0, p1 = path[s], path[s + 1]
        close = swept_close_pairs(p0, p1, d_safe, first, second)
        if contacts is not None:
            close |= contacts[s][:, first, second]
        close &= alive[:, first] & alive[:, second]
        hit = (close @ incidence) > 0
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
    return StepEvents(collided, breached, arrived, exits, close_any @ incidence,
                      close_any.sum(axis=-1), index)
