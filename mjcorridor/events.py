"""Per-step events (docs/design.md section 4): swept collisions, breaches, exit crossings.

Evaluated on a path of positions (one segment in kinematic mode, one per substep in
physics mode), vectorised over substeps, worlds, UAVs and UAV pairs. The result is that of
walking the substeps in order, where a UAV that ends on a substep is out of the airspace
for the later ones and a UAV that crosses an intermediate exit is measured against the
next corridor from the following substep on. Substep s is the segment path[s] -> path[s+1].

How: each UAV's own timeline (exit crossings, breach or arrival) does not depend on the
others until it ends, so it is found with one pass over all substeps per corridor visited
(a second pass only for the few UAVs that crossed an intermediate exit). Collisions need
order: pair p first comes close at substep F_p, which counts only if neither UAV ended
before; the earliest candidate collision of a world is always real, so the collisions are
settled earliest first, one distinct substep per round. The exact swept and exit-disc
tests run only where cheap bounds (bounding balls, the exit plane) leave a candidate.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .geometry import FloatArray, dot, segment_crosses_disc
from .routes import Local, Measure, PackedRoutes, measure

BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]
BOUND_MARGIN = 1e-6
"""Slack on the bounding-ball test of close_on_substeps, far above rounding errors."""
PAIR = (np.array([0]), np.array([1]))
PLANE_SLACK = 1e-9
"""Slack on the plane test that picks the candidates for the exact exit-disc test."""


class StepEvents(NamedTuple):
    """Events of one env step, (B, N) unless noted."""

    collided: BoolArray
    breached: BoolArray
    arrived: BoolArray
    obstacle: BoolArray      # hit an obstacle
    exits: IntArray          # intermediate exit discs crossed this step
    partners: IntArray       # UAVs this one collided with this step
    pairs: IntArray          # (B,) colliding pairs in the world this step
    corridor_index: IntArray  # after the step
    where: Measure           # of path[-1] in the corridors of the start of the step


class Timeline(NamedTuple):
    """Each UAV's own events over the substeps of a step, ignoring the other UAVs.

    end: (B, N) substep of its breach or arrival, S if none, -1 if it does not fly.
    arrives: (B, N) that end is the arrival. crossings: (worlds, uavs, substeps) arrays of
    the intermediate exits crossed, one entry per corridor pass. where: the measure of
    path[-1] in the corridors the UAVs started the step in.
    """

    end: IntArray
    arrives: BoolArray
    crossings: list[tuple[IntArray, IntArray, IntArray]]
    where: Measure


@functools.lru_cache(maxsize=32)
def pair_indices(n: int) -> tuple[IntArray, IntArray]:
    """The N(N-1)/2 unordered UAV pairs (i < j): their first and second UAVs."""
    return np.triu_indices(n, 1)


def pair_counts(pairs: BoolArray, first: IntArray, second: IntArray, n: int) -> IntArray:
    """(B, N) how many of the (B, P) marked pairs each UAV is in (marked pairs are few: a
    count of those beats a (B, P) @ (P, N) incidence product, integer or BLAS)."""
    w, p = np.nonzero(pairs)
    rows, size = w * n, pairs.shape[0] * n
    return (np.bincount(rows + first[p], minlength=size)
            + np.bincount(rows + second[p], minlength=size)).reshape(pairs.shape[0], n)


def swept_close_pairs(path: FloatArray, d_safe: float, first: IntArray, second: IntArray
                      ) -> BoolArray:
    """(S, ..., P): pair (first[p], second[p]) moving straight from path[s] to path[s+1]
    (S+1, ..., N, 3) comes closer than d_safe at some time of substep s."""
    rel = np.take(path, first, axis=-2) - np.take(path, second, axis=-2)
    d0 = rel[:-1]
    dd = rel[1:] - d0
    dd2 = dot(dd, dd)
    t = np.clip(dot(d0, dd) / np.where(dd2 > 0, -dd2, -1.0), 0.0, 1.0)
    closest = d0 + t[..., None] * dd
    return dot(closest, closest) < d_safe * d_safe


def close_on_substeps(path: FloatArray, flying: BoolArray, d_safe: float, first: IntArray,
                      second: IntArray) -> BoolArray:
    """(S, B, P): the swept check of every pair on every substep of `path` (S+1, B, N, 3).

    Pairs with a UAV not flying may come out either way (they do not count). With several
    substeps, only pairs whose bounding balls over the step (centre midway between the
    end points, radius the farthest substep point) come within d_safe are checked: the
    check costs S times the bound, and UAVs seldom come that close.
    """
    steps = path.shape[0] - 1
    if steps == 1:
        return swept_close_pairs(path, d_safe, first, second)
    centre = 0.5 * (path[0] + path[-1])                                        # (B, N, 3)
    offset = path - centre
    reach = np.sqrt(dot(offset, offset)).max(axis=0)                           # (B, N)
    gap = centre[:, first] - centre[:, second]
    bound = reach[:, first] + reach[:, second] + d_safe + BOUND_MARGIN
    near = flying[:, first] & flying[:, second] & (dot(gap, gap) < bound * bound)
    close = np.zeros((steps,) + near.shape, dtype=bool)
    w, p = np.nonzero(near)
    ends = path[:, w[:, None], np.stack([first[p], second[p]], axis=-1)]       # (S+1, K, 2, 3)
    close[:, w, p] = swept_close_pairs(ends, d_safe, PAIR[0], PAIR[1])[..., 0]
    return close


def first_true(mask: BoolArray, none: int) -> IntArray:
    """Index of the first True along axis 0 of `mask`, `none` where there is none."""
    return np.where(mask.any(axis=0), mask.argmax(axis=0), none)


def exit_crossings(path: FloatArray, local: Local) -> BoolArray:
    """(S, ...): substep s crosses the exit disc of `local` (see segment_crosses_disc).

    A plane test on the S+1 points (with slack, so it never misses a crossing) picks the
    candidates; the exact test runs on those only (a few UAVs per step).
    """
    side = dot(path - local.exit_center, local.exit_normal)
    through = (side[:-1] < PLANE_SLACK) & (side[1:] >= -PLANE_SLACK)
    crossed = np.zeros(through.shape, dtype=bool)
    at = np.nonzero(through)
    if len(at[0]):
        uav = at[1:]
        crossed[at] = segment_crosses_disc(path[:-1][at], path[1:][at],
                                           local.exit_center[uav], local.exit_normal[uav],
                                           local.radius[uav])
    return crossed


def first_own_events(path: FloatArray, local: Local, inside: BoolArray,
                     uavs: BoolArray | None = None, after: IntArray | None = None
                     ) -> tuple[tuple, IntArray, BoolArray]:
    """The UAVs with an event along `path` (S+1, ...): crossing the exit of `local` (...)
    or ending a substep outside it (`inside`, (S, ...): measure(local, path[1:]).inside),
    counting only substeps s > `after` (...) if given.

    uavs: (...) bool, the UAVs to consider (default all). Returns the indices of the UAVs
    with an event (a tuple of M-arrays, as np.nonzero), the substep of their first event
    and whether it is an exit crossing (else a breach), each (M,).
    """
    steps = path.shape[0] - 1
    crossed = exit_crossings(path, local)
    event = crossed | ~inside
    if after is not None:
        event &= np.arange(steps).reshape((steps,) + (1,) * (event.ndim - 1)) > after
    if uavs is not None:
        event &= uavs
    who = np.nonzero(event.any(axis=0))
    when = event[(slice(None),) + who].argmax(axis=0)
    return who, when, crossed[(when,) + who]


class OwnPaths(NamedTuple):
    """Each UAV's own path through a network: its corridor numbers (B, N, P), padded, and
    its length (B, N). The corridor index of the events is then the position on it."""

    corridors: IntArray
    length: IntArray


def own_timelines(path: FloatArray, corridor_index: IntArray, flying: BoolArray,
                  routes: PackedRoutes, local: Local, paths: OwnPaths | None = None
                  ) -> Timeline:
    """Each flying UAV's exit crossings and breach or arrival along `path` (S+1, B, N, 3):
    on its world's route (corridor k, then k + 1) or, with `paths`, on its own path."""
    steps = path.shape[0] - 1
    last = (np.broadcast_to(routes.num_corridors - 1, flying.shape) if paths is None
            else paths.length - 1)
    end = np.where(flying, steps, -1)
    arrives = np.zeros(flying.shape, dtype=bool)
    crossings = []
    where = measure(local, path[1:])
    (w, i), at, through = first_own_events(path, local, where.inside, flying)
    index = corridor_index[w, i]
    while len(w):
        on = through & (index < last[w, i])     # crossed an intermediate exit
        end[w, i] = np.where(on, steps, at)
        arrives[w, i] = through & ~on
        if not on.any():
            break
        w, i, at, index = w[on], i[on], at[on], index[on] + 1
        crossings.append((w, i, at))
        more = at < steps - 1                   # substeps left to fly in the next corridor
        if not more.any():
            break
        w, i, at, index = w[more], i[more], at[more], index[more]
        nxt = routes.local_at(w, index if paths is None else paths.corridors[w, i, index])
        (m,), at, through = first_own_events(path[:, w, i], nxt,
                                             measure(nxt, path[1:, w, i]).inside, after=at)
        w, i, index = w[m], i[m], index[m]
    return Timeline(end, arrives, crossings, Measure(*(a[-1] for a in where)))


def settle_collisions(close: BoolArray, end: IntArray, first: IntArray, second: IntArray
                      ) -> tuple[IntArray, IntArray, BoolArray]:
    """Collisions in substep order.

    close: (S, B, P) pairs close on each substep. end: (B, N) substep of each UAV's own
    end (S if none, -1 if not flying). Pair p counts if it comes close first on a substep
    no later than the ends of both its UAVs, collisions included.
    Returns the (B, N) collision substep (S + 1 where none), the ends with collisions and
    the (B, P) pairs that count.
    """
    never = close.shape[0] + 1
    collision = np.full(end.shape, never)
    if not close.any():
        return collision, end, np.zeros(close.shape[1:], dtype=bool)
    if close.shape[0] == 1:                  # one substep: no order, flying pairs count
        counted = close[0] & (end[:, first] >= 0) & (end[:, second] >= 0)
        collision = np.where(pair_counts(counted, first, second, end.shape[1]) > 0, 0, never)
        return collision, np.minimum(end, collision), counted
    touch = first_true(close, never)                                        # (B, P)
    settled = np.full((end.shape[0], 1), -1)
    while True:
        valid = touch <= np.minimum(end[:, first], end[:, second])
        pending = np.where(valid & (touch > settled), touch, never)
        earliest = pending.min(axis=1, keepdims=True, initial=never)
        hit = pair_counts(valid & (touch == earliest), first, second, end.shape[1]) > 0
        collision = np.where(hit, earliest, collision)
        end = np.minimum(end, collision)
        if not ((pending > earliest) & (pending < never)).any():
            return collision, end, valid    # the pairs still valid stay valid: none later
        settled = np.where(earliest < never, earliest, settled)


def detect(path: FloatArray, corridor_index: IntArray, flying: BoolArray,
           routes: PackedRoutes, d_safe: float, contacts: BoolArray | None = None,
           local: Local | None = None, obstacle_hit: IntArray | None = None,
           paths: OwnPaths | None = None, backend: str = "numpy") -> StepEvents:
    """Events of the UAVs in `flying` along `path` (S+1, B, N, 3).

    contacts: optional (S, B, N, N) pair contacts reported by a physics engine per substep;
    they count as collisions in addition to the swept check.
    local: routes.local(corridor_index), if the caller has it already.
    obstacle_hit: optional (B, N) substep of each UAV's first obstacle hit (S where none).
    paths: on a network, each UAV's own path (corridor_index is the position on it, and
    `local` must be given: the corridors it points to).
    A UAV ends at its first event; on the same substep a collision comes before an obstacle
    hit, which comes before a breach or an arrival (docs/design.md section 4).
    backend: "numba" finds the colliding pairs of a one-substep path without contacts
    (kinematic mode) with the cell list of ``kernels.swept_pairs`` (the same events, in
    O(N)); otherwise, and with "numpy", all pairs are tested.
    """
    steps = path.shape[0] - 1
    sparse = backend == "numba" and steps == 1 and contacts is None
    if not sparse:
        first, second = pair_indices(path.shape[2])
        close = close_on_substeps(path, flying, d_safe, first, second)     # (S, B, P)
        if contacts is not None:
            close |= contacts[:, :, first, second]
    own = own_timelines(path, corridor_index, flying, routes,
                        routes.local(corridor_index) if local is None else local, paths)
    end = own.end
    if obstacle_hit is not None:    # a hit no later than the UAV's own end ends it there
        hits = flying & (obstacle_hit < steps) & (obstacle_hit <= own.end)
        end = np.where(hits, obstacle_hit, own.end)
    if sparse:
        collision, end, partners, pairs = _settle_sparse(path, flying, d_safe, end)
    else:
        collision, end, counted = settle_collisions(close, end, first, second)
        partners = pair_counts(counted, first, second, flying.shape[1])
        pairs = counted.sum(axis=-1)
    collided = collision <= steps
    obstacle = np.zeros_like(collided) if obstacle_hit is None else hits & ~collided
    ended_alone = (own.end >= 0) & (own.end < steps) & ~collided & ~obstacle
    exits = np.zeros(flying.shape, dtype=np.int64)
    for w, i, at in own.crossings:
        exits[w, i] += at < end[w, i]
    return StepEvents(collided, ended_alone & ~own.arrives, ended_alone & own.arrives,
                      obstacle, exits, partners, pairs, corridor_index + exits, own.where)


def _settle_sparse(path: FloatArray, flying: BoolArray, d_safe: float, end: IntArray
                   ) -> tuple[IntArray, IntArray, IntArray, IntArray]:
    """settle_collisions of one substep from the colliding flying pairs that
    kernels.swept_pairs lists: the collision substep (B, N) (0, or 2 where none), the ends
    with collisions, the partners (B, N) and the pairs (B,) of each world."""
    from .kernels import swept_pairs
    b, n = flying.shape
    first, second = swept_pairs(np.ascontiguousarray(path[0].reshape(b * n, 3)),
                                np.ascontiguousarray(path[1].reshape(b * n, 3)),
                                flying.reshape(-1), b, n, d_safe)
    partners = (np.bincount(first, minlength=b * n)
                + np.bincount(second, minlength=b * n)).reshape(b, n)
    collision = np.where(partners > 0, 0, 2)
    return (collision, np.minimum(end, collision), partners,
            np.bincount(first // n, minlength=b))
