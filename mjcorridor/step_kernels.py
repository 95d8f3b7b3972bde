"""The numba kernel behind kernels.kinematic_step: a kinematic env step of every world in one
compiled call (imported only when the "numba" backend runs). See mjcorridor.kernels.

Each quantity is formed with the numpy step's operations in the numpy step's order, so that
the two give the same bits: numpy's einsum sums R[i, 0] x0 + R[i, 2] x2 first, then
R[i, 1] x1, for a rotation of points ("...ij,...j") and in index order for its transpose
("...ji,...j"); np.sum and np.linalg.norm over three coordinates sum them in order; numba
compiles without fastmath, so no multiply-add is fused, and its sin, cos, hypot and arctan2
are the C library's, as numpy's are.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .cell_lists import swept_pairs
from .names import ARRIVED, BREACHED, COLLIDED, FLYING, OBSTACLE, TIMEOUT
from .obs_kernels import SELF_DIM, own_row

_jit = njit(cache=True, nogil=True)

PLANE_SLACK = 1e-9       # events.PLANE_SLACK
ANGLE_SLACK = 1e-12      # routes.measure's slack on a torus's end angles
TORUS = 1                # geometry.TORUS
HALF_PI = 0.5 * np.pi


@_jit
def _measure(rot, anchor, kind, radius, length, major, mu, p, out_q):
    """routes.measure of one point p (3,) in one corridor; writes its standard-frame
    position into out_q (3,) and returns (wall, inside, progress)."""
    d0 = p[0] - anchor[0]
    d1 = p[1] - anchor[1]
    d2 = p[2] - anchor[2]
    for a in range(3):    # numpy's order; its sum starts from +0.0 (the sign of a zero)
        out_q[a] = ((rot[a, 0] * d0 + rot[a, 2] * d2) + rot[a, 1] * d1) + 0.0
    q0, q1, q2 = out_q[0], out_q[1], out_q[2]
    axial = math.hypot(q0, q1)
    if kind == TORUS:               # (numpy takes the angle of every point, and drops it)
        angle = math.atan2(q1, q0)
        wall = math.hypot(axial - major, q2) - radius
        within = (angle >= mu - ANGLE_SLACK) and (angle <= HALF_PI + ANGLE_SLACK)
        progress = (angle - mu) / (HALF_PI - mu)
    else:
        wall = axial - radius
        within = abs(q2) <= 0.5 * length
        progress = q2 / length + 0.5
    return wall, (wall <= 0) and within, progress


@_jit
def _crosses_exit(p0, p1, center, normal, radius):
    """events.exit_crossings of one segment: the plane test with slack, then
    geometry.segment_crosses_disc (both sides are geometry.dot(p - center, normal))."""
    s0 = ((p0[0] - center[0]) * normal[0] + (p0[1] - center[1]) * normal[1]
          + (p0[2] - center[2]) * normal[2])
    s1 = ((p1[0] - center[0]) * normal[0] + (p1[1] - center[1]) * normal[1]
          + (p1[2] - center[2]) * normal[2])
    if not (s0 < PLANE_SLACK and s1 >= -PLANE_SLACK and s0 < 0.0 and s1 >= 0.0):
        return False
    t = s0 / (s0 - s1)
    h0 = (p0[0] + t * (p1[0] - p0[0])) - center[0]
    h1 = (p0[1] + t * (p1[1] - p0[1])) - center[1]
    h2 = (p0[2] + t * (p1[2] - p0[2])) - center[2]
    return math.sqrt((h0 * h0 + h1 * h1) + h2 * h2) <= radius


@_jit
def _hits_obstacle(p0, p1, obstacle_start, obstacle_end, threshold2):
    """A UAV moving from p0 to p1 comes within the threshold (threshold2 its square) of one
    of its world's obstacles (rows of obstacle_start -> obstacle_end, (M, 3)): for each,
    obstacles.swept_within of the relative position r0 -> r1, operation for operation."""
    for j in range(obstacle_start.shape[0]):
        r0x = p0[0] - obstacle_start[j, 0]
        r0y = p0[1] - obstacle_start[j, 1]
        r0z = p0[2] - obstacle_start[j, 2]
        ex = (p1[0] - obstacle_end[j, 0]) - r0x
        ey = (p1[1] - obstacle_end[j, 1]) - r0y
        ez = (p1[2] - obstacle_end[j, 2]) - r0z
        dd2 = ex * ex + ey * ey + ez * ez
        t = (r0x * ex + r0y * ey + r0z * ez) / (-dd2 if dd2 > 0 else -1.0)
        t = min(max(t, 0.0), 1.0)
        cx = r0x + ex * t
        cy = r0y + ey * t
        cz = r0z + ez * t
        if cx * cx + cy * cy + cz * cz < threshold2:
            return True
    return False


@_jit
def _gather(local, packed, w, i, c):
    """Copy corridor c of world w's packed arrays into UAV (w, i)'s rows of the caches:
    local and packed are the 9 arrays of routes.Local, (B, N, ...) and (B, K, ...)."""
    local[0][w, i] = packed[0][w, c]
    local[1][w, i] = packed[1][w, c]
    local[2][w, i] = packed[2][w, c]
    local[3][w, i] = packed[3][w, c]
    local[4][w, i] = packed[4][w, c]
    local[5][w, i] = packed[5][w, c]
    local[6][w, i] = packed[6][w, c]
    local[7][w, i] = packed[7][w, c]
    local[8][w, i] = packed[8][w, c]


@_jit
def kinematic_step(actions, pos, vel, status, index, steps, flight_steps, local, where, packed,
                   corridors, last, obstacle_start, obstacle_end, obstacle_threshold, limits,
                   rewards, t_max, finish, features, has_paths, lookahead, inv_position,
                   zero_status):
    """One kinematic env step of every world: what the numpy path of stepping.step does
    from the actions to the own states (kinematics.action_to_acceleration, the rotation to
    the world frame, KinematicBackend.advance, obstacles.first_hit_substep, events.detect
    with one substep and the cell lists' swept pairs, the corridor caches of
    stepping.track, rewards.reward_terms, the statuses and counters, observations.own_state).

    actions, pos, vel (B, N, 3); status (B, N) int8, written in place: the events' statuses,
    and if `finish` TIMEOUT at t_max; index (B, N) corridor index (a position on the own
    path where `corridors` (B, N, P) is not empty); steps (B,) and flight_steps (B, N), in
    place: flight_steps counts the step of the flying UAVs, steps (if `finish`) that of the
    worlds where one flew; local: the 9 routes.Local arrays of the UAVs' current corridors
    (B, N, ...), updated in place for the UAVs that cross an exit, and where: the 4
    routes.Measure arrays (B, N, ...), the measure of pos' in them, in place; packed: the 9
    Local arrays of the corridor table (B, K, ...); last (B, N) the last corridor index of
    each UAV's route or path; obstacle_start/_end (B, M, 3) the obstacles' path of the step
    (M = 0: none) and the hit distance; limits (a_max, dt, v_max, d_safe); rewards: the 7
    coefficients in rewards.TERMS order. finish: no traffic (the truncations at t_max, the
    steps and the done worlds are this kernel's; under traffic the caller's). features
    (B, K+1, 5), has_paths, lookahead, inv_position and zero_status as obs_kernels.own_state
    takes them.

    Returns (pos', vel', index', flags (6, B, N): collided, breached, arrived, obstacle,
    terminated, truncated (False unless `finish`); counts (2, B, N): exits, partners; pairs
    (B,); done (B,) (False unless `finish`); sums (8, B, N): the 7 terms and the reward; own
    (B, N, SELF_DIM)); the measure of a UAV that crossed an exit is in its new corridor, the
    others' in their old one.
    """
    b, n = status.shape
    a_max, dt, v_max, d_safe = limits[0], limits[1], limits[2], limits[3]
    new_pos = pos.copy()
    new_vel = vel.copy()
    q, wall, inside, progress = where
    flying = status == FLYING
    crossed = np.zeros((b, n), dtype=np.bool_)
    own_end = np.zeros((b, n), dtype=np.bool_)      # breach or arrival on the substep
    arrives = np.zeros((b, n), dtype=np.bool_)
    hit = np.zeros((b, n), dtype=np.bool_)
    threshold2 = obstacle_threshold * obstacle_threshold
    obstacles = obstacle_start.shape[1] > 0
    kind, anchor, rot, radius, length, major, mu, exit_c, exit_n = local
    accel = np.empty(3)
    for w in range(b):
        for i in range(n):
            if flying[w, i]:
                rho = actions[w, i, 0] * a_max
                theta = actions[w, i, 1] * np.pi
                phi = (2.0 * actions[w, i, 2] - 1.0) * np.pi
                planar = rho * math.sin(theta)
                s0 = planar * math.cos(phi)
                s1 = planar * math.sin(phi)
                s2 = rho * math.cos(theta)
                r = rot[w, i]
                for a in range(3):
                    accel[a] = (r[0, a] * s0 + r[1, a] * s1) + r[2, a] * s2
                for a in range(3):
                    new_vel[w, i, a] = vel[w, i, a] + accel[a] * dt
                v = new_vel[w, i]
                speed = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
                if speed > v_max:
                    scale = v_max / max(speed, 1e-300)
                    for a in range(3):
                        v[a] = v[a] * scale
                for a in range(3):
                    new_pos[w, i, a] = pos[w, i, a] + 0.5 * (vel[w, i, a] + v[a]) * dt
            wall[w, i], inside[w, i], progress[w, i] = _measure(
                rot[w, i], anchor[w, i], kind[w, i], radius[w, i], length[w, i], major[w, i],
                mu[w, i], new_pos[w, i], q[w, i])
            if flying[w, i]:
                crossed[w, i] = _crosses_exit(pos[w, i], new_pos[w, i], exit_c[w, i],
                                              exit_n[w, i], radius[w, i])
                own_end[w, i] = (crossed[w, i] and index[w, i] >= last[w, i]) or (
                    not crossed[w, i] and not inside[w, i])
                arrives[w, i] = crossed[w, i] and index[w, i] >= last[w, i]
                if obstacles:
                    hit[w, i] = _hits_obstacle(pos[w, i], new_pos[w, i], obstacle_start[w],
                                               obstacle_end[w], threshold2)
    first, second = swept_pairs(pos.reshape(b * n, 3), new_pos.reshape(b * n, 3),
                                flying.reshape(b * n), b, n, d_safe)
    counts = np.zeros((2, b, n), dtype=np.int64)
    exits, partners = counts[0], counts[1]
    pairs = np.zeros(b, dtype=np.int64)
    for p in range(len(first)):
        partners[first[p] // n, first[p] % n] += 1
        partners[second[p] // n, second[p] % n] += 1
        pairs[first[p] // n] += 1
    flags = np.zeros((6, b, n), dtype=np.bool_)
    collided, breached, arrived, obstacle, terminated, truncated = (
        flags[0], flags[1], flags[2], flags[3], flags[4], flags[5])
    new_index = index.copy()
    for w in range(b):
        for i in range(n):
            collided[w, i] = partners[w, i] > 0
            obstacle[w, i] = hit[w, i] and not collided[w, i]
            alone = own_end[w, i] and not collided[w, i] and not obstacle[w, i]
            breached[w, i] = alone and not arrives[w, i]
            arrived[w, i] = alone and arrives[w, i]
            if crossed[w, i] and not own_end[w, i] and not hit[w, i] and not collided[w, i]:
                exits[w, i] = 1
                new_index[w, i] += 1
                c = (new_index[w, i] if corridors.shape[2] == 0
                     else corridors[w, i, new_index[w, i]])
                _gather(local, packed, w, i, c)
                wall[w, i], inside[w, i], progress[w, i] = _measure(
                    rot[w, i], anchor[w, i], kind[w, i], radius[w, i], length[w, i],
                    major[w, i], mu[w, i], new_pos[w, i], q[w, i])
    sums = np.empty((8, b, n))
    for w in range(b):
        for i in range(n):
            charged = 1.0 if flying[w, i] and not arrived[w, i] else 0.0
            sums[0, w, i] = rewards[0] * (1.0 if arrived[w, i] else 0.0)
            sums[1, w, i] = rewards[1] * float(exits[w, i])
            sums[2, w, i] = rewards[2] * (1.0 if breached[w, i] else 0.0)
            sums[3, w, i] = rewards[3] * (1.0 if collided[w, i] else 0.0)
            sums[4, w, i] = rewards[4] * (1.0 if flying[w, i] else 0.0)
            sums[5, w, i] = rewards[5] * float(pairs[w] - partners[w, i]) * charged
            sums[6, w, i] = rewards[6] * (1.0 if obstacle[w, i] else 0.0)
            total = 0.0               # the Python sum of the terms in TERMS order, from 0
            for t in range(7):
                total = total + sums[t, w, i]
            sums[7, w, i] = total
    done = np.zeros(b, dtype=np.bool_)
    for w in range(b):
        live = False
        for i in range(n):
            live = live or flying[w, i]
            flight_steps[w, i] += flying[w, i]
            if collided[w, i]:
                status[w, i] = COLLIDED
            elif breached[w, i]:
                status[w, i] = BREACHED
            elif arrived[w, i]:
                status[w, i] = ARRIVED
            elif obstacle[w, i]:
                status[w, i] = OBSTACLE
            terminated[w, i] = (collided[w, i] or breached[w, i] or arrived[w, i]
                                or obstacle[w, i])
        if finish:
            steps[w] += live
            done[w] = live
            for i in range(n):
                if status[w, i] == FLYING and steps[w] >= t_max:
                    status[w, i] = TIMEOUT
                    truncated[w, i] = True
                done[w] = done[w] and status[w, i] != FLYING
    own = np.zeros((b, n, SELF_DIM), dtype=np.float32)
    for w in range(b):
        for i in range(n):
            if status[w, i] != zero_status:
                own_row(own[w, i], w, i, new_vel, new_index, rot, radius, q, wall, progress,
                        features, corridors, last[w, i], has_paths, lookahead, inv_position,
                        1.0 / v_max)
    return new_pos, new_vel, new_index, flags, counts, pairs, done, sums, own


@_jit
def track(local, packed, corridors, index, pos, q, wall, inside, progress, worlds, uavs):
    """stepping.track of the UAVs (worlds[m], uavs[m]): gather the current corridor
    (corridor index, or its corridor number on the own path where `corridors` (B, N, P) is
    not empty) into the caches `local` (the 9 routes.Local arrays, (B, N, ...)) and measure
    the position there into q, wall, inside and progress (B, N, ...), in place."""
    for m in range(len(worlds)):
        w, i = worlds[m], uavs[m]
        c = index[w, i] if corridors.shape[2] == 0 else corridors[w, i, index[w, i]]
        _gather(local, packed, w, i, c)
        wall[w, i], inside[w, i], progress[w, i] = _measure(
            local[2][w, i], local[1][w, i], local[0][w, i], local[3][w, i], local[4][w, i],
            local[5][w, i], local[6][w, i], pos[w, i], q[w, i])
