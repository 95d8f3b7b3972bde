"""The numba kernels behind kernels.own_state, kernels.pair_gaps, kernels.tokens and
kernels.observe: the observation (observations.own_state and observations.neighbor_tokens)
of the "numba" backend (imported only when that backend runs). See mjcorridor.kernels.

Each value is formed with the numpy path's operations in its order and cast to float32 where
it casts, so that the two give the same bits: the own velocity is numpy einsum's rotation of
points (R[i, 0] x0 + R[i, 2] x2, then + R[i, 1] x1), an obstacle token's rotation sums the
three products in index order as _merge_obstacles does, and the obstacle distances are
obstacles.squared_distances' (coordinates in order). The rotation of the UAV pair tokens is
numpy's matmul, which calls the BLAS numpy was built with (OpenBLAS: fused multiply-adds on
CPUs that have them). `observe` makes the tokens in one call, that rotation by _blas_turn
(OpenBLAS's dgemm arithmetic on such CPUs); kernels.turns_like_matmul checks it against
np.matmul on the machine, and where they differ `pair_gaps` gives the differences that
matmul turns and `tokens` takes its result.
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import njit
from numba.core import cgutils
from numba.core import types as numba_types
from numba.core.extending import intrinsic

from .cell_lists import nearest_neighbours

_jit = njit(cache=True, nogil=True)

SELF_DIM = 20            # observations.SELF_DIM
MOTION_AND_DISTANCE = 7  # observations.TOKEN_DIM: the type flags start at this column


@_jit
def own_state(worlds, uavs, vel, index, rotation, radius, q, wall, progress, features,
              corridors, length, has_paths, lookahead, inv_position, inv_speed, status,
              zero_status):
    """(C, SELF_DIM) observations.own_state of the UAVs (worlds[c], uavs[c]); those whose
    status is zero_status (-1: none) are zeros. features (B, K+1, 5) of all worlds;
    corridors (B, N, P) and length (B, N) their own paths if has_paths."""
    out = np.zeros((len(worlds), SELF_DIM), dtype=np.float32)
    num_corridors = features.shape[1] - 1
    for c in range(len(worlds)):
        w, i = worlds[c], uavs[c]
        if status[w, i] != zero_status:
            own_row(out[c], w, i, vel, index, rotation, radius, q, wall, progress, features,
                    corridors, length[w, i] - 1 if has_paths else num_corridors - 1,
                    has_paths, lookahead, inv_position, inv_speed)
    return out


@_jit
def own_row(out, w, i, vel, index, rotation, radius, q, wall, progress, features, corridors,
            last_index, has_paths, lookahead, inv_position, inv_speed):
    """Write UAV (w, i)'s own state into out (SELF_DIM,) (every column); last_index: the
    corridor index of the end of its route or path (see own_state)."""
    num_corridors = features.shape[1] - 1
    k = index[w, i]
    last = k == last_index
    if has_paths:
        corridor = corridors[w, i, k]
        following = (num_corridors if last
                     else corridors[w, i, min(k + 1, corridors.shape[2] - 1)])
    else:
        corridor = k
        following = k + 1
    nxt = num_corridors if (last or not lookahead) else following
    for a in range(3):
        out[a] = np.float32(q[w, i, a] * inv_position)
        # einsum's order; its sum starts from +0.0, so "+ 0.0" gives its zero's sign
        out[3 + a] = np.float32((((rotation[w, i, a, 0] * vel[w, i, 0]
                                   + rotation[w, i, a, 2] * vel[w, i, 2])
                                  + rotation[w, i, a, 1] * vel[w, i, 1]) + 0.0) * inv_speed)
    for e in range(5):
        out[6 + e] = np.float32(features[w, corridor, e])
        out[15 + e] = np.float32(features[w, nxt, e])
    out[11] = 1.0 if k == 0 else 0.0
    out[12] = 1.0 if last else 0.0
    out[13] = np.float32(wall[w, i] / radius[w, i])
    out[14] = np.float32(1.0 - progress[w, i])


@_jit
def _scaled(pos, vel, inv_range, inv_speed, num_worlds, num_uavs):
    """The scaled state (B N, 6) (positions / sensing radius, velocities / v_max) and its
    positions (B N, 3)."""
    rows = num_worlds * num_uavs
    state = np.empty((rows, 6))
    position = np.empty((rows, 3))
    for r in range(rows):
        w, i = r // num_uavs, r % num_uavs
        for a in range(3):
            state[r, a] = pos[w, i, a] * inv_range
            state[r, 3 + a] = vel[w, i, a] * inv_speed
            position[r, a] = state[r, a]
    return state, position


@_jit
def pair_gaps(pos, vel, flying, inv_range, inv_speed, num_worlds, num_uavs, m):
    """The scaled state (B N, 6) (positions / sensing radius, velocities / v_max), each flying
    UAV's m nearest flying UAVs within the sensing radius (cell_lists.nearest_neighbours:
    near, seen, dist2, (B N, m)) and the state differences neighbour minus observer
    (B N m, 6), zeros for padding (observations.neighbor_tokens' `picked`)."""
    rows = num_worlds * num_uavs
    state, position = _scaled(pos, vel, inv_range, inv_speed, num_worlds, num_uavs)
    near, seen, dist2 = nearest_neighbours(position, flying.reshape(-1), num_worlds, num_uavs,
                                           m)
    picked = np.empty((rows * m, 6))
    for r in range(rows):
        for s in range(m):
            j = near[r, s]
            for a in range(6):
                picked[r * m + s, a] = state[j, a] - state[r, a]
    return state, seen, dist2, picked


@intrinsic
def _fma(typingctx, x, y, z):
    """x * y + z rounded once (LLVM's fma: the CPU's fused multiply-add, or libm's fma)."""
    def codegen(context, builder, signature, args):
        d = ir.DoubleType()
        fma = cgutils.get_or_insert_function(builder.module, ir.FunctionType(d, [d, d, d]),
                                             "llvm.fma.f64")
        return builder.call(fma, args)
    double = numba_types.float64
    return double(double, double, double), codegen


@_jit
def _blas_turn(x0, x1, x2, rot, a):
    """Row (x0, x1, x2) times column a of rot's transpose as OpenBLAS's dgemm kernel for
    Haswell and later forms it (multiply-adds fused, in index order, then the zeroed output
    added: its zero's sign), which np.matmul calls for neighbor_tokens' rotation."""
    return _fma(x2, rot[a, 2], _fma(x1, rot[a, 1], x0 * rot[a, 0])) + 0.0


@_jit
def blas_turned(rows, rotation):
    """(P, M, 3) rows x the transposes of rotation (P, 3, 3) by _blas_turn (what
    kernels.turns_like_matmul compares with np.matmul)."""
    out = np.empty(rows.shape)
    for p in range(rows.shape[0]):
        for r in range(rows.shape[1]):
            for a in range(3):
                out[p, r, a] = _blas_turn(rows[p, r, 0], rows[p, r, 1], rows[p, r, 2],
                                          rotation[p], a)
    return out


@_jit
def observe(pos, vel, flying, rotation, obstacle_pos, obstacle_vel, types, inv_range,
            inv_speed, m, k, reserve, width, token_types):
    """tokens(...) of pair_gaps(...) in one call, the differences turned by _blas_turn
    instead of np.matmul: where kernels.turns_like_matmul(m) holds, the same bits."""
    b, n = flying.shape
    state, position = _scaled(pos, vel, inv_range, inv_speed, b, n)
    near, seen, dist2 = nearest_neighbours(position, flying.reshape(-1), b, n, m)
    return _tokens(np.empty((b, n, 0, 3)), near, True, seen, dist2, state, flying, rotation,
                   obstacle_pos, obstacle_vel, types, inv_range, inv_speed, k, reserve, width,
                   token_types)


@_jit
def tokens(turned, seen, dist2, state, flying, rotation, obstacle_pos, obstacle_vel, types,
           inv_range, inv_speed, k, reserve, width, token_types):
    """observations.neighbor_tokens from pair_gaps' outputs and `turned`, matmul's rotation
    of its differences ((B, N, 2m, 3)): the tokens (B, N, k, width) float32 and mask (B, N, k)
    int8, obstacles (B, M, 3) merged in by distance (UAVs first on ties), and with `reserve`
    (obstacle_slots, where M > 0) the nearest `reserve` seen obstacles kept when more than
    k tokens are seen."""
    return _tokens(turned, np.empty((0, 0), dtype=np.int64), False, seen, dist2, state, flying,
                   rotation, obstacle_pos, obstacle_vel, types, inv_range, inv_speed, k,
                   reserve, width, token_types)


@_jit
def _tokens(turned, near, fused, seen, dist2, state, flying, rotation, obstacle_pos,
            obstacle_vel, types, inv_range, inv_speed, k, reserve, width, token_types):
    """tokens' body; `fused`: the UAV pairs' motion from the neighbours `near` (B N, m) and
    _blas_turn instead of from `turned`."""
    b, n = flying.shape
    m = seen.shape[1]
    mo = obstacle_pos.shape[1]
    if mo == 0:
        reserve = 0
    wide = k + reserve
    out = np.zeros((b, n, k, width), dtype=np.float32)
    mask = np.zeros((b, n, k), dtype=np.int8)
    merged = np.zeros((wide, width), dtype=np.float32)
    merged_mask = np.zeros(wide, dtype=np.int8)
    is_obstacle = np.zeros(wide, dtype=np.bool_)
    uav = np.empty((max(m, 1), width), dtype=np.float32)
    near_d2 = np.empty(mo)
    near_j = np.empty(mo, dtype=np.int64)
    rel = np.empty(6)
    for w in range(b):
        for i in range(n):
            r = w * n + i
            merged[:] = 0.0
            merged_mask[:] = 0
            is_obstacle[:] = False
            u = 0
            for s in range(m):
                if fused:
                    j, rot = near[r, s], rotation[w, i]
                    for h in range(0, 6, 3):
                        x0 = state[j, h] - state[r, h]
                        x1 = state[j, h + 1] - state[r, h + 1]
                        x2 = state[j, h + 2] - state[r, h + 2]
                        for a in range(3):
                            merged[s, h + a] = np.float32(_blas_turn(x0, x1, x2, rot, a))
                else:
                    for a in range(3):
                        merged[s, a] = np.float32(turned[w, i, 2 * s, a])
                        merged[s, 3 + a] = np.float32(turned[w, i, 2 * s + 1, a])
                merged[s, 6] = np.float32(math.sqrt(dist2[r, s]))
                if seen[r, s]:
                    merged_mask[s] = 1
                    u += 1
                if token_types:
                    merged[s, MOTION_AND_DISTANCE] = np.float32(merged_mask[s])
            total = u
            seen_obstacles = 0
            if mo > 0 and flying[w, i]:
                # the seen obstacles by (distance, index), as one stable sort would rank them
                for j in range(mo):
                    d0 = obstacle_pos[w, j, 0] * inv_range - state[r, 0]
                    d1 = obstacle_pos[w, j, 1] * inv_range - state[r, 1]
                    d2_ = obstacle_pos[w, j, 2] * inv_range - state[r, 2]
                    d2 = d0 * d0
                    d2 += d1 * d1
                    d2 += d2_ * d2_
                    if d2 < 1.0:
                        e = seen_obstacles
                        while e > 0 and near_d2[e - 1] > d2:
                            near_d2[e] = near_d2[e - 1]
                            near_j[e] = near_j[e - 1]
                            e -= 1
                        near_d2[e] = d2
                        near_j[e] = j
                        seen_obstacles += 1
            if seen_obstacles:
                uav[:u] = merged[:u]
                total = min(u + seen_obstacles, wide)
                a_next, o_next = 0, 0
                rot = rotation[w, i]
                for p in range(total):
                    if a_next < u and (o_next == seen_obstacles
                                       or dist2[r, a_next] <= near_d2[o_next]):
                        merged[p] = uav[a_next]
                        a_next += 1
                    else:
                        j = near_j[o_next]
                        for a in range(3):
                            rel[a] = obstacle_pos[w, j, a] * inv_range - state[r, a]
                            rel[3 + a] = obstacle_vel[w, j, a] * inv_speed - state[r, 3 + a]
                        for a in range(3):
                            for h in range(2):
                                merged[p, 3 * h + a] = np.float32(
                                    rel[3 * h] * rot[a, 0] + rel[3 * h + 1] * rot[a, 1]
                                    + rel[3 * h + 2] * rot[a, 2])
                        merged[p, 6] = np.float32(math.sqrt(near_d2[o_next]))
                        for c in range(MOTION_AND_DISTANCE, width):
                            merged[p, c] = 0.0
                        if token_types:
                            merged[p, MOTION_AND_DISTANCE + types[j]] = 1.0
                        is_obstacle[p] = True
                        o_next += 1
                    merged_mask[p] = 1
            if total > k:        # _reserve_obstacles: the first `reserve` obstacles kept
                kept = 0
                for p in range(total):
                    if is_obstacle[p] and kept < reserve:
                        kept += 1
                others = k - kept
                slot, obstacles = 0, 0
                for p in range(total):
                    take = False
                    if is_obstacle[p] and obstacles < reserve:
                        obstacles += 1
                        take = True
                    elif others > 0:
                        others -= 1
                        take = True
                    if take:
                        out[w, i, slot] = merged[p]
                        mask[w, i, slot] = 1
                        slot += 1
            else:
                out[w, i] = merged[:k]
                mask[w, i] = merged_mask[:k]
    return out, mask
