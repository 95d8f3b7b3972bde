"""The numba kernels behind mjcorridor.kernels (imported only when the "numba" backend runs:
importing numba costs about half a second). See mjcorridor.kernels for what they do."""

from __future__ import annotations

import numpy as np
from numba import njit

ALL_PAIRS_BELOW = 48
"""Worlds with fewer flying UAVs than this test all pairs instead of building a cell list."""
CELL_SLACK = 1e-6
"""Cells are this much (relative) wider than the search radius: a pair within the radius
is then in adjacent cells whatever the rounding of the cell coordinates."""

_jit = njit(cache=True, nogil=True)

_HASH = (73856093, 19349663, 83492791)


@_jit
def _cells(pos, rows, scale, size):
    """Bucket of each UAV of `rows` in a hash table of `size` (a power of 2) buckets of the
    grid of cell width 1 / scale, its cell coordinates (R, 3), and the UAVs sorted by
    bucket: (start (size + 1,), order (R,) positions into rows, cells (R, 3))."""
    count = len(rows)
    cells = np.empty((count, 3), dtype=np.int64)
    bucket = np.empty(count, dtype=np.int64)
    start = np.zeros(size + 1, dtype=np.int64)
    for r in range(count):
        for a in range(3):
            cells[r, a] = np.int64(np.floor(pos[rows[r], a] * scale))
        h = (cells[r, 0] * _HASH[0]) ^ (cells[r, 1] * _HASH[1]) ^ (cells[r, 2] * _HASH[2])
        bucket[r] = h & (size - 1)
        start[bucket[r] + 1] += 1
    for s in range(size):
        start[s + 1] += start[s]
    fill = start[:-1].copy()
    order = np.empty(count, dtype=np.int64)
    for r in range(count):
        order[fill[bucket[r]]] = r
        fill[bucket[r]] += 1
    return start, order, cells


@_jit
def _around(cell, size, buckets):
    """The distinct buckets of the 27 cells around `cell` into `buckets`; returns their
    count (hash collisions would otherwise visit a UAV twice)."""
    found = 0
    for dx in range(-1, 2):
        for dy in range(-1, 2):
            for dz in range(-1, 2):
                h = (((cell[0] + dx) * _HASH[0]) ^ ((cell[1] + dy) * _HASH[1])
                     ^ ((cell[2] + dz) * _HASH[2])) & (size - 1)
                new = True
                for q in range(found):
                    if buckets[q] == h:
                        new = False
                        break
                if new:
                    buckets[found] = h
                    found += 1
    return found


@_jit
def _flying_rows(flying, base, num_uavs):
    """The rows base .. base + num_uavs - 1 (one world) whose UAV flies, in order."""
    count = 0
    for i in range(base, base + num_uavs):
        count += flying[i]
    rows = np.empty(count, dtype=np.int64)
    count = 0
    for i in range(base, base + num_uavs):
        if flying[i]:
            rows[count] = i
            count += 1
    return rows


@_jit
def _table_size(count):
    size = 1
    while size < 2 * count:
        size *= 2
    return size


@_jit
def _offer(best_d, best_j, kept, m, d2, j):
    """Insert candidate j at squared distance d2 into the observer's m nearest (sorted by
    distance, then index: numpy's stable argsort over candidates in index order); returns
    how many are kept."""
    if kept == m and (d2 > best_d[m - 1] or (d2 == best_d[m - 1] and j > best_j[m - 1])):
        return kept
    slot = kept if kept < m else m - 1
    while slot > 0 and (best_d[slot - 1] > d2 or (best_d[slot - 1] == d2
                                                  and best_j[slot - 1] > j)):
        best_d[slot] = best_d[slot - 1]
        best_j[slot] = best_j[slot - 1]
        slot -= 1
    best_d[slot] = d2
    best_j[slot] = j
    return kept + 1 if kept < m else m


@_jit
def _gap2(pos, i, j):
    """Squared distance of rows j and i, as the numpy step forms it (j - i by coordinate)."""
    g0 = pos[j, 0] - pos[i, 0]
    g1 = pos[j, 1] - pos[i, 1]
    g2 = pos[j, 2] - pos[i, 2]
    return g0 * g0 + g1 * g1 + g2 * g2


@_jit
def nearest_neighbours(pos, flying, num_worlds, num_uavs, m, grid_from=ALL_PAIRS_BELOW):
    """The m nearest other flying UAVs within distance 1 of each flying UAV.

    pos: (B N, 3) positions in units of the sensing radius; flying: (B N,) bool. Returns
    (near (B N, m) rows of the neighbours, nearest first, ties to the lower index, the
    observer's own row as padding; seen (B N, m) bool; dist2 (B N, m) their squared
    distances, 0 for padding). A world of at least `grid_from` flying UAVs uses the cell
    list, a smaller one all pairs (the same result)."""
    rows_all = num_worlds * num_uavs
    near = np.empty((rows_all, m), dtype=np.int64)
    seen = np.zeros((rows_all, m), dtype=np.bool_)
    dist2 = np.zeros((rows_all, m), dtype=np.float64)
    best_d = np.empty(max(m, 1))
    best_j = np.empty(max(m, 1), dtype=np.int64)
    buckets = np.empty(27, dtype=np.int64)
    scale = 1.0 / (1.0 + CELL_SLACK)
    for w in range(num_worlds):
        base = w * num_uavs
        for i in range(base, base + num_uavs):
            for s in range(m):
                near[i, s] = i
        if m == 0:
            continue
        rows = _flying_rows(flying, base, num_uavs)
        count = len(rows)
        grid = count >= grid_from
        if grid:
            size = _table_size(count)
            start, order, cells = _cells(pos, rows, scale, size)
        for r in range(count):
            i = rows[r]
            kept = 0
            if grid:
                found = _around(cells[r], size, buckets)
                for q in range(found):
                    for e in range(start[buckets[q]], start[buckets[q] + 1]):
                        j = rows[order[e]]
                        if j != i:
                            d2 = _gap2(pos, i, j)
                            if d2 < 1.0:
                                kept = _offer(best_d, best_j, kept, m, d2, j)
            else:
                for e in range(count):
                    j = rows[e]
                    if j != i:
                        d2 = _gap2(pos, i, j)
                        if d2 < 1.0:
                            kept = _offer(best_d, best_j, kept, m, d2, j)
            for s in range(kept):
                near[i, s] = best_j[s]
                seen[i, s] = True
                dist2[i, s] = best_d[s]
    return near, seen, dist2


@_jit
def _swept_close(start, end, i, j, d_safe2):
    """Pair (i, j) moving straight from `start` to `end` rows comes closer than d_safe:
    events.swept_close_pairs, operation for operation."""
    d0 = start[i, 0] - start[j, 0]    # scalars: an array here is a heap allocation per pair
    d1 = start[i, 1] - start[j, 1]
    d2 = start[i, 2] - start[j, 2]
    e0 = (end[i, 0] - end[j, 0]) - d0
    e1 = (end[i, 1] - end[j, 1]) - d1
    e2 = (end[i, 2] - end[j, 2]) - d2
    dd2 = e0 * e0 + e1 * e1 + e2 * e2
    t = (d0 * e0 + d1 * e1 + d2 * e2) / (-dd2 if dd2 > 0 else -1.0)
    t = min(max(t, 0.0), 1.0)
    c0 = d0 + t * e0
    c1 = d1 + t * e1
    c2 = d2 + t * e2
    return c0 * c0 + c1 * c1 + c2 * c2 < d_safe2


@_jit
def swept_pairs(start, end, flying, num_worlds, num_uavs, d_safe, grid_from=ALL_PAIRS_BELOW):
    """The flying pairs (i < j in their world) whose straight segments from `start` to `end`
    (B N, 3 each) come closer than d_safe. Returns (first, second) (P,) rows, in no
    particular order; `grid_from` as in nearest_neighbours. The cells are d_safe plus twice
    the longest move of the world wide: a pair that comes within d_safe starts within
    d_safe plus both moves."""
    first = np.empty(16, dtype=np.int64)
    second = np.empty(16, dtype=np.int64)
    found_pairs = 0
    buckets = np.empty(27, dtype=np.int64)
    d_safe2 = d_safe * d_safe
    for w in range(num_worlds):
        base = w * num_uavs
        rows = _flying_rows(flying, base, num_uavs)
        count = len(rows)
        reach = 0.0
        for i in rows:
            move = np.sqrt((end[i, 0] - start[i, 0]) ** 2 + (end[i, 1] - start[i, 1]) ** 2
                           + (end[i, 2] - start[i, 2]) ** 2)
            reach = max(reach, move)
        grid = count >= grid_from
        if grid:
            size = _table_size(count)
            scale = 1.0 / ((d_safe + 2.0 * reach) * (1.0 + CELL_SLACK))
            start_b, order, cells = _cells(start, rows, scale, size)
        for r in range(count):
            i = rows[r]
            if grid:
                found = _around(cells[r], size, buckets)
                for q in range(found):
                    for e in range(start_b[buckets[q]], start_b[buckets[q] + 1]):
                        j = rows[order[e]]
                        if j > i and _swept_close(start, end, i, j, d_safe2):
                            first, second, found_pairs = _push(first, second, found_pairs,
                                                               i, j)
            else:
                for e in range(r + 1, count):
                    j = rows[e]
                    if _swept_close(start, end, i, j, d_safe2):
                        first, second, found_pairs = _push(first, second, found_pairs, i, j)
    return first[:found_pairs].copy(), second[:found_pairs].copy()


@_jit
def _push(first, second, count, i, j):
    """Append pair (i, j) to the first `count` entries of first and second (grown by
    doubling when full); returns the arrays and the new count."""
    if count == len(first):
        grown = (np.empty(2 * count, dtype=np.int64), np.empty(2 * count, dtype=np.int64))
        grown[0][:count] = first
        grown[1][:count] = second
        first, second = grown
    first[count] = i
    second[count] = j
    return first, second, count + 1


@_jit
def blocked_departures(pos, flying, due, flight, stream, num_worlds, num_uavs, clearance2,
                       grid_from=ALL_PAIRS_BELOW):
    """(B N,) bool: the due slots whose spawn point is not clear (traffic.Traffic.departing):
    a flying UAV, or a due flight of the same stream numbered lower, closer than the
    clearance (its square: clearance2) to it. pos: (B N, 3) (a waiting slot's row is its
    spawn point); flying, due: (B N,) bool; flight, stream: (B N,) int64; `grid_from` as in
    nearest_neighbours.

    A long queue waits on a few spawn points, so the due flights are listed in flight
    order, cell by cell: a due slot reads those of its cells only up to its own number."""
    blocked = np.zeros(num_worlds * num_uavs, dtype=np.bool_)
    buckets = np.empty(27, dtype=np.int64)
    scale = 1.0 / (np.sqrt(clearance2) * (1.0 + CELL_SLACK))
    for w in range(num_worlds):
        world = np.arange(w * num_uavs, (w + 1) * num_uavs)
        waiting = world[due[world]]
        if len(waiting) == 0:
            continue
        waiting = waiting[np.argsort(flight[waiting], kind="mergesort")]
        airborne = world[flying[world]]
        grid = len(waiting) + len(airborne) >= grid_from
        size = _table_size(max(len(waiting), len(airborne)) if grid else 1)
        start_f, order_f, _ = _cells(pos, airborne, scale, size if grid else 1)
        start_d, order_d, cells = _cells(pos, waiting, scale, size if grid else 1)
        for r in range(len(waiting)):
            i = waiting[r]
            found = _around(cells[r], size, buckets) if grid else 1
            if not grid:
                buckets[0] = 0
            for q in range(found):
                for e in range(start_f[buckets[q]], start_f[buckets[q] + 1]):
                    if _gap2(pos, i, airborne[order_f[e]]) < clearance2:
                        blocked[i] = True
                for e in range(start_d[buckets[q]], start_d[buckets[q] + 1]):
                    j = waiting[order_d[e]]
                    if flight[j] >= flight[i] or blocked[i]:
                        break
                    if stream[j] == stream[i] and _gap2(pos, i, j) < clearance2:
                        blocked[i] = True
    return blocked
