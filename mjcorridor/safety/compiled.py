"""The safety filter's numba kernels (the batch's backend "numba"; imported only then): the
certificate's check (certificate.check) and the QP's Dykstra sweeps (qp.project), row by
row, with the numpy functions' arithmetic. numpy stays the reference
(tests/test_safety_compiled.py)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_jit = njit(cache=True, nogil=True)


@_jit
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@_jit
def _inside(x, y, z, r, kind, anchor, rotation, radius, length, major, mu, margin):
    """Whether (x, y, z) is inside row r's corridor by margin (rows' arrays and the row
    index, not views: scalar reads)."""
    dx, dy, dz = x - anchor[r, 0], y - anchor[r, 1], z - anchor[r, 2]
    q0 = rotation[r, 0, 0] * dx + rotation[r, 0, 1] * dy + rotation[r, 0, 2] * dz
    q1 = rotation[r, 1, 0] * dx + rotation[r, 1, 1] * dy + rotation[r, 1, 2] * dz
    q2 = rotation[r, 2, 0] * dx + rotation[r, 2, 1] * dy + rotation[r, 2, 2] * dz
    axial = math.hypot(q0, q1)
    if kind == 1:
        wall = math.hypot(axial - major, q2) - radius
        angle = math.atan2(q1, q0)
        within = angle >= mu - 1e-12 and angle <= 0.5 * np.pi + 1e-12
    else:
        wall = axial - radius
        within = abs(q2) <= 0.5 * length
    return wall <= 0.0 and within and wall <= -margin


@_jit
def _crosses(ax, ay, az, bx, by, bz, center, normal, r, radius):
    """Whether the segment a-b crosses row r's exit disc (centre, normal) of `radius`."""
    c0, c1, c2 = center[r, 0], center[r, 1], center[r, 2]
    n0, n1, n2 = normal[r, 0], normal[r, 1], normal[r, 2]
    s0 = (ax - c0) * n0 + (ay - c1) * n1 + (az - c2) * n2
    s1 = (bx - c0) * n0 + (by - c1) * n1 + (bz - c2) * n2
    if not (s0 < 0.0 and s1 >= 0.0):
        return False
    t = s0 / (s0 - s1)
    hx = ax + t * (bx - ax) - c0
    hy = ay + t * (by - ay) - c1
    hz = az + t * (bz - az) - c2
    return math.sqrt(hx * hx + hy * hy + hz * hz) <= radius


@_jit
def _clip(x):
    return min(max(x, 0.0), 1.0)


@_jit
def _segment_params(d1x, d1y, d1z, d2x, d2y, d2z, rx, ry, rz):
    """The parameters s, t in [0, 1] of the closest points p0 + s d1 and q0 + t d2 of two
    segments (r = p0 - q0), as certificate.segment_distance takes them."""
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    b = d1x * d2x + d1y * d2y + d1z * d2z
    c = d1x * rx + d1y * ry + d1z * rz
    f = d2x * rx + d2y * ry + d2z * rz
    tiny = 1e-18
    denom = a * e - b * b
    s = _clip((b * f - c * e) / denom) if denom > tiny * max(a * e, tiny) else 0.0
    if not a > tiny:
        s = 0.0
    t = (b * s + f) / e if e > tiny else 0.0
    t_c = _clip(t)
    if (t != t_c or e <= tiny) and a > tiny:
        s = _clip((b * t_c - c) / a)
    return s, t_c


@_jit
def _segment_gap(p0x, p0y, p0z, p1x, p1y, p1z, q0x, q0y, q0z, q1x, q1y, q1z):
    d1x, d1y, d1z = p1x - p0x, p1y - p0y, p1z - p0z
    d2x, d2y, d2z = q1x - q0x, q1y - q0y, q1z - q0z
    rx, ry, rz = p0x - q0x, p0y - q0y, p0z - q0z
    s, t_c = _segment_params(d1x, d1y, d1z, d2x, d2y, d2z, rx, ry, rz)
    gx = rx + s * d1x - t_c * d2x
    gy = ry + s * d1y - t_c * d2y
    gz = rz + s * d1z - t_c * d2z
    return math.sqrt(gx * gx + gy * gy + gz * gz)


@_jit
def _point_gap(px, py, pz, q0x, q0y, q0z, q1x, q1y, q1z):
    dx, dy, dz = q1x - q0x, q1y - q0y, q1z - q0z
    dd = dx * dx + dy * dy + dz * dz
    rx, ry, rz = px - q0x, py - q0y, pz - q0z
    t = _clip((rx * dx + ry * dy + rz * dz) / (dd if dd > 0 else 1.0))
    gx, gy, gz = rx - t * dx, ry - t * dy, rz - t * dz
    return math.sqrt(gx * gx + gy * gy + gz * gz)


@_jit
def _check(r, a0, a1, a2, c0, v0, h_kind, h_anchor, h_rot, h_radius, h_length, h_major, h_mu,
           h_exit_c, h_exit_n, t_kind, t_anchor, t_rot, t_radius, t_length, t_major, t_mu,
           t_exit_c, t_exit_n, has_next, here_last, there_last, normal, bound, obstacle,
           obstacle_v, clearance, dt, v_max, a_max, margin, steps, ray, pts, early):
    """certificate.check of acceleration (a0, a1, a2) for row r: (wall, obstacle, pair)
    ok; with `early` it returns at the first failed group (the others then read ok)."""
    cx, cy, cz = c0[r, 0], c0[r, 1], c0[r, 2]
    vx, vy, vz = v0[r, 0], v0[r, 1], v0[r, 2]
    wx = vx + a0 * dt
    wy = vy + a1 * dt
    wz = vz + a2 * dt
    speed = math.sqrt(wx * wx + wy * wy + wz * wz)
    if speed > v_max:
        scale = v_max / max(speed, 1e-300)
        wx, wy, wz = wx * scale, wy * scale, wz * scale
    c1x, c1y, c1z = cx + 0.5 * (vx + wx) * dt, cy + 0.5 * (vy + wy) * dt, \
        cz + 0.5 * (vz + wz) * dt
    speed = math.sqrt(wx * wx + wy * wy + wz * wz)
    ux, uy, uz = (wx / speed, wy / speed, wz / speed) if speed > 0.0 else (0.0, 0.0, 0.0)
    pts[0, 0], pts[0, 1], pts[0, 2] = cx, cy, cz
    along, u_prev = 0.0, speed
    for k in range(steps + 1):
        if k:
            u = max(speed - k * a_max * dt, 0.0)
            along += 0.5 * (u_prev + u) * dt
            u_prev = u
        pts[k + 1, 0] = c1x + along * ux
        pts[k + 1, 1] = c1y + along * uy
        pts[k + 1, 2] = c1z + along * uz
    moved, done, ok = False, False, True
    for k in range(1, steps + 2):
        ax, ay, az = pts[k - 1, 0], pts[k - 1, 1], pts[k - 1, 2]
        px, py, pz = pts[k, 0], pts[k, 1], pts[k, 2]
        ch = _crosses(ax, ay, az, px, py, pz, h_exit_c, h_exit_n, r,
                      h_radius[r] - margin)
        ct = _crosses(ax, ay, az, px, py, pz, t_exit_c, t_exit_n, r,
                      t_radius[r] - margin)
        arrive_here = (not moved) and ch and here_last[r]
        enter = (not moved) and ch and (not here_last[r]) and has_next[r]
        now_there = moved or enter
        arrive_there = now_there and ct and there_last[r] and has_next[r]
        if now_there:
            fine = arrive_there or _inside(px, py, pz, r, t_kind[r], t_anchor, t_rot,
                                           t_radius[r], t_length[r], t_major[r],
                                           t_mu[r], margin)
        else:
            fine = arrive_here or _inside(px, py, pz, r, h_kind[r], h_anchor, h_rot,
                                          h_radius[r], h_length[r], h_major[r],
                                          h_mu[r], margin)
        ok = ok and (done or fine)
        done = done or arrive_here or arrive_there
        moved = now_there
    if early and not ok:
        return False, True, True
    sx, sy, sz = pts[steps + 1, 0], pts[steps + 1, 1], pts[steps + 1, 2]
    pair_ok = True
    # step m of the new motion runs along pts[m]-pts[m + 1]: it keeps to the side
    # of the pair's plane of braking step m
    for j in range(normal.shape[1]):
        for m in range(steps + 1):
            nx, ny, nz = normal[r, j, m, 0], normal[r, j, m, 1], normal[r, j, m, 2]
            side = max(nx * pts[m, 0] + ny * pts[m, 1] + nz * pts[m, 2],
                       nx * pts[m + 1, 0] + ny * pts[m + 1, 1] + nz * pts[m + 1, 2])
            if not side <= bound[r, j, m]:
                pair_ok = False
                break
        if not pair_ok:
            break
    if early and not pair_ok:
        return ok, True, False
    left = math.ceil(speed / (a_max * dt) - 1e-9)
    for m in range(obstacle.shape[1]):
        if clearance[r, m] == -np.inf:
            continue
        ox, oy, oz = obstacle[r, m, 0], obstacle[r, m, 1], obstacle[r, m, 2]
        gx, gy, gz = obstacle_v[r, m, 0], obstacle_v[r, m, 1], obstacle_v[r, m, 2]
        o1x, o1y, o1z = ox + gx * dt, oy + gy * dt, oz + gz * dt
        span = (left + 1.0) * dt
        near = min(_segment_gap(cx, cy, cz, c1x, c1y, c1z, ox, oy, oz, o1x, o1y, o1z),
                   _segment_gap(c1x, c1y, c1z, sx, sy, sz, o1x, o1y, o1z,
                                o1x + gx * span, o1y + gy * span, o1z + gz * span),
                   _point_gap(sx, sy, sz, o1x, o1y, o1z, o1x + gx * ray,
                              o1y + gy * ray, o1z + gz * ray))
        if not near >= clearance[r, m]:
            return ok, False, pair_ok
    return ok, True, pair_ok


@_jit
def check_rows(c0, v0, accel, h_kind, h_anchor, h_rot, h_radius, h_length, h_major, h_mu,
               h_exit_c, h_exit_n, t_kind, t_anchor, t_rot, t_radius, t_length, t_major, t_mu,
               t_exit_c, t_exit_n, has_next, here_last, there_last, normal, bound, obstacle,
               obstacle_v, clearance, dt, v_max, a_max, margin, steps, ray, early):
    """certificate.check for candidates accel (C, R, 3): (wall, obstacle, pair) (C, R); with
    `early` each stops at its first failed group (only their conjunction is then whole)."""
    n_c, n_r = accel.shape[0], accel.shape[1]
    wall = np.ones((n_c, n_r), dtype=np.bool_)
    obst = np.ones((n_c, n_r), dtype=np.bool_)
    pair = np.ones((n_c, n_r), dtype=np.bool_)
    pts = np.empty((steps + 2, 3))
    for ci in range(n_c):
        for r in range(n_r):
            wall[ci, r], obst[ci, r], pair[ci, r] = _check(
                r, accel[ci, r, 0], accel[ci, r, 1], accel[ci, r, 2], c0, v0, h_kind, h_anchor,
                h_rot, h_radius, h_length, h_major, h_mu, h_exit_c, h_exit_n, t_kind, t_anchor,
                t_rot, t_radius, t_length, t_major, t_mu, t_exit_c, t_exit_n, has_next,
                here_last, there_last, normal, bound, obstacle, obstacle_v, clearance, dt,
                v_max, a_max, margin, steps, ray, pts, early)
    return wall, obst, pair


@_jit
def choose_rows(cands, dist, halts, penalty, c0, v0, h_kind, h_anchor, h_rot, h_radius,
                h_length, h_major, h_mu, h_exit_c, h_exit_n, t_kind, t_anchor, t_rot, t_radius,
                t_length, t_major, t_mu, t_exit_c, t_exit_n, has_next, here_last, there_last,
                normal, bound, obstacle, obstacle_v, clearance, dt, v_max, a_max, margin,
                steps, ray):
    """filter.choose's pick among candidates cands (C, R, 3) at distances dist (C, R) from
    the wanted action, and the tier of the one picked (R,): the candidates are checked in
    the order of their cost as if certified (the brake last where it halts, `halts`), and
    the first certified one is numpy's argmin (a certified candidate costs less than
    penalty / 2 + 2 a_max, an uncertified one at least penalty); only a row with none
    certified gets every candidate's whole verdict."""
    n_c, n_r = cands.shape[0], cands.shape[1]
    pick = np.empty(n_r, dtype=np.int64)
    best = np.zeros(n_r, dtype=np.int64)
    pts = np.empty((steps + 2, 3))
    key = np.empty(n_c)
    tried = np.empty(n_c, dtype=np.bool_)
    for r in range(n_r):
        for c in range(n_c):
            last = 0.5 if c == n_c - 1 and halts[r] else 0.0
            key[c] = last * penalty + dist[c, r]
            tried[c] = False
        pick[r] = -1
        for _ in range(n_c):
            c = -1
            for k in range(n_c):
                if not tried[k] and (c < 0 or key[k] < key[c]):
                    c = k
            tried[c] = True
            wall, obst, pair = _check(
                r, cands[c, r, 0], cands[c, r, 1], cands[c, r, 2], c0, v0, h_kind, h_anchor,
                h_rot, h_radius, h_length, h_major, h_mu, h_exit_c, h_exit_n, t_kind, t_anchor,
                t_rot, t_radius, t_length, t_major, t_mu, t_exit_c, t_exit_n, has_next,
                here_last, there_last, normal, bound, obstacle, obstacle_v, clearance, dt,
                v_max, a_max, margin, steps, ray, pts, True)
            if wall and obst and pair:
                pick[r] = c
                break
        if pick[r] >= 0:
            continue
        cost = np.inf
        for c in range(n_c):
            wall, obst, pair = _check(
                r, cands[c, r, 0], cands[c, r, 1], cands[c, r, 2], c0, v0, h_kind, h_anchor,
                h_rot, h_radius, h_length, h_major, h_mu, h_exit_c, h_exit_n, t_kind, t_anchor,
                t_rot, t_radius, t_length, t_major, t_mu, t_exit_c, t_exit_n, has_next,
                here_last, there_last, normal, bound, obstacle, obstacle_v, clearance, dt,
                v_max, a_max, margin, steps, ray, pts, False)
            tier = 1 if wall and obst else (2 if wall else 3)
            last = 0.5 if c == n_c - 1 and halts[r] else 0.0
            here = (tier + last) * penalty + dist[c, r]
            if here < cost:
                cost, pick[r], best[r] = here, c, tier
        if best[r] == 3:
            pick[r] = n_c - 1
    return pick, best


@_jit
def project_rows(a_nom, g, h, v, a_max, v_max, dt, iterations):
    """qp.project, row by row."""
    rows, k = h.shape
    out = a_nom.copy()
    incr = np.zeros((k + 2, 3))
    norms = np.empty(k)
    for r in range(rows):
        x0, x1, x2 = a_nom[r, 0], a_nom[r, 1], a_nom[r, 2]
        incr[:] = 0.0
        for j in range(k):
            norms[j] = max(g[r, j, 0] ** 2 + g[r, j, 1] ** 2 + g[r, j, 2] ** 2, 1e-300)
        e0, e1, e2 = -v[r, 0] / dt, -v[r, 1] / dt, -v[r, 2] / dt
        for _ in range(iterations):
            s0, s1, s2 = x0, x1, x2
            for j in range(k + 2):
                y0, y1, y2 = x0 + incr[j, 0], x1 + incr[j, 1], x2 + incr[j, 2]
                if j < k:
                    excess = max(g[r, j, 0] * y0 + g[r, j, 1] * y1 + g[r, j, 2] * y2 - h[r, j],
                                 0.0) / norms[j]
                    n0 = y0 - excess * g[r, j, 0]
                    n1 = y1 - excess * g[r, j, 1]
                    n2 = y2 - excess * g[r, j, 2]
                else:
                    c0, c1, c2, rad = ((0.0, 0.0, 0.0, a_max) if j == k
                                       else (e0, e1, e2, v_max / dt))
                    d0, d1, d2 = y0 - c0, y1 - c1, y2 - c2
                    norm = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
                    scale = rad / max(norm, 1e-300) if norm > rad else 1.0
                    n0, n1, n2 = c0 + d0 * scale, c1 + d1 * scale, c2 + d2 * scale
                incr[j, 0], incr[j, 1], incr[j, 2] = y0 - n0, y1 - n1, y2 - n2
                x0, x1, x2 = n0, n1, n2
            if max(abs(x0 - s0), abs(x1 - s1), abs(x2 - s2)) <= 1e-13:
                break
        out[r, 0], out[r, 1], out[r, 2] = x0, x1, x2
    return out


@_jit
def _closest(path, i, j, k):
    """certificate.segment_distance of the segments path[i, k]-path[i, k + 1] and
    path[j, k]-path[j, k + 1]: the parameters s, t (scalar reads: no array views)."""
    d1x, d1y = path[i, k + 1, 0] - path[i, k, 0], path[i, k + 1, 1] - path[i, k, 1]
    d1z = path[i, k + 1, 2] - path[i, k, 2]
    d2x, d2y = path[j, k + 1, 0] - path[j, k, 0], path[j, k + 1, 1] - path[j, k, 1]
    d2z = path[j, k + 1, 2] - path[j, k, 2]
    rx, ry = path[i, k, 0] - path[j, k, 0], path[i, k, 1] - path[j, k, 1]
    rz = path[i, k, 2] - path[j, k, 2]
    return _segment_params(d1x, d1y, d1z, d2x, d2y, d2z, rx, ry, rz)


@_jit
def _braking_path(c, v, b, i, dt, a_max, steps, out):
    """certificate.braking_trajectory of UAV (b, i) into out[i] (steps + 2, 3)."""
    v0, v1, v2 = v[b, i, 0], v[b, i, 1], v[b, i, 2]
    speed = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    u0, u1, u2 = (v0 / speed, v1 / speed, v2 / speed) if speed > 0.0 else (0.0, 0.0, 0.0)
    along, u_prev = 0.0, speed
    for k in range(steps + 1):
        if k:
            u = max(speed - k * a_max * dt, 0.0)
            along += 0.5 * (u_prev + u) * dt
            u_prev = u
        out[i, k, 0] = c[b, i, 0] + along * u0
        out[i, k, 1] = c[b, i, 1] + along * u1
        out[i, k, 2] = c[b, i, 2] + along * u2
    for d in range(3):
        out[i, steps + 1, d] = out[i, steps, d]


@_jit
def pair_planes_rows(c, v, sensed, row, n_rows, clearance, dt, v_max, a_max, steps, split,
                     rounding):
    """certificate.pair_planes, UAV (b, i)'s planes in output row row[b, i] (those of
    every UAV of a sensed pair have one): normal (n_rows, N, K+1, 3), bound
    (n_rows, N, K+1)."""
    n_b, n = c.shape[0], c.shape[1]
    normal = np.zeros((n_rows, n, steps + 1, 3))
    bound = np.zeros((n_rows, n, steps + 1))
    path = np.empty((n, steps + 2, 3))
    x, y, g = np.empty(3), np.empty(3), np.empty(3)
    floor = split * v_max
    for b in range(n_b):
        for i in range(n):
            _braking_path(c, v, b, i, dt, a_max, steps, path)
        for i in range(n):
            for j in range(i + 1, n):
                if not (sensed[b, i, j] or sensed[b, j, i]):
                    continue
                for k in range(steps + 1):
                    s, t = _closest(path, i, j, k)
                    for d in range(3):
                        x[d] = path[i, k, d] + s * (path[i, k + 1, d] - path[i, k, d])
                        y[d] = path[j, k, d] + t * (path[j, k + 1, d] - path[j, k, d])
                        g[d] = y[d] - x[d]
                    size = math.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2])
                    if size <= 1e-12:
                        for d in range(3):
                            g[d] = c[b, j, d] - c[b, i, d]
                    norm = math.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2])
                    for d in range(3):
                        g[d] = g[d] / norm if norm > 0.0 else 0.0
                    own = max(v[b, i, 0] * g[0] + v[b, i, 1] * g[1] + v[b, i, 2] * g[2],
                              0.0) + floor
                    other = max(-(v[b, j, 0] * g[0] + v[b, j, 1] * g[1] + v[b, j, 2] * g[2]),
                                0.0) + floor
                    slack = size - clearance - 2 * rounding
                    if sensed[b, i, j]:
                        for d in range(3):
                            normal[row[b, i], j, k, d] = g[d]
                        bound[row[b, i], j, k] = (g[0] * x[0] + g[1] * x[1] + g[2] * x[2]
                                                  + rounding
                                                  + own / (own + other) * slack)
                    if sensed[b, j, i]:
                        for d in range(3):
                            normal[row[b, j], i, k, d] = -g[d]
                        bound[row[b, j], i, k] = (-g[0] * y[0] - g[1] * y[1] - g[2] * y[2]
                                                  + rounding + other / (own + other) * slack)
    return normal, bound


@_jit
def sensed_pairs(p, flying, radius):
    """(B, N, N) which flying UAVs sense each other (centre distance <= radius; not
    itself), as filter.certified_state computes it."""
    n_b, n = p.shape[0], p.shape[1]
    out = np.zeros((n_b, n, n), dtype=np.bool_)
    for b in range(n_b):
        for i in range(n):
            for j in range(n):
                if i != j and flying[b, i] and flying[b, j]:
                    d0, d1, d2 = p[b, i, 0] - p[b, j, 0], p[b, i, 1] - p[b, j, 1], \
                        p[b, i, 2] - p[b, j, 2]
                    out[b, i, j] = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) <= radius
    return out


@_jit
def _offset(point, kind, anchor, rotation, major, out):
    """barriers.wall_barrier's offset of a point from the centre line, standard frame."""
    dx, dy, dz = point[0] - anchor[0], point[1] - anchor[1], point[2] - anchor[2]
    q0 = rotation[0, 0] * dx + rotation[0, 1] * dy + rotation[0, 2] * dz
    q1 = rotation[1, 0] * dx + rotation[1, 1] * dy + rotation[1, 2] * dz
    q2 = rotation[2, 0] * dx + rotation[2, 1] * dy + rotation[2, 2] * dz
    if kind == 1:
        scale = major / max(math.hypot(q0, q1), 1e-12)
        out[0], out[1], out[2] = q0 - q0 * scale, q1 - q1 * scale, q2
    else:
        out[0], out[1], out[2] = q0, q1, 0.0


@_jit
def _half_space(gap0, u0, now, reach, share, brake, dt, gamma):
    """barriers.half_space of one active barrier: its h (g is its direction)."""
    k = 0.5 * dt * dt
    lo = max(gap0 - reach, 0.0)
    hi = max(gap0 + reach, lo + 1e-9)
    f_lo, f_hi = math.sqrt(2.0 * brake * lo), math.sqrt(2.0 * brake * hi)
    slope = (f_hi - f_lo) / (hi - lo)
    barrier = (f_lo + slope * (gap0 - lo) - u0 - (1.0 - gamma) * now) / (slope * k + dt)
    return share * min(barrier, gap0 / k)


@_jit
def _wall_row(p, v, kind, anchor, rotation, radius, major, dt, margin, a_max, brake, gamma,
              g, scratch):
    """barriers.wall_barrier then half_space: writes g (3,), returns h."""
    for d in range(3):
        scratch[d] = p[d] + v[d] * dt
    _offset(scratch, kind, anchor, rotation, major, scratch)
    dist = math.sqrt(scratch[0] ** 2 + scratch[1] ** 2 + scratch[2] ** 2)
    if dist > 1e-12:
        n0, n1, n2 = scratch[0] / dist, scratch[1] / dist, scratch[2] / dist
    else:
        n0, n1, n2 = 1.0, 0.0, 0.0
    for d in range(3):
        g[d] = rotation[0, d] * n0 + rotation[1, d] * n1 + rotation[2, d] * n2
    _offset(p, kind, anchor, rotation, major, scratch)
    now_dist = math.sqrt(scratch[0] ** 2 + scratch[1] ** 2 + scratch[2] ** 2)
    u = _dot(g, v)
    limit = radius - margin
    b = a_max * brake
    now = math.sqrt(2.0 * b * max(limit - now_dist, 0.0)) - u
    return _half_space(limit - dist, u, now, 0.5 * a_max * dt * dt, 1.0, b, dt, gamma)


@_jit
def _relative_row(p, v, q, w, clearance, dt, a_max, brake, share, gamma, g):
    """barriers.relative_barrier then half_space: writes g (3,), returns h."""
    d0, d1, d2 = q[0] - p[0], q[1] - p[1], q[2] - p[2]
    dist = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    if dist > 1e-12:
        g[0], g[1], g[2] = d0 / dist, d1 / dist, d2 / dist
    else:
        g[0], g[1], g[2] = 1.0, 0.0, 0.0
    u = g[0] * (v[0] - w[0]) + g[1] * (v[1] - w[1]) + g[2] * (v[2] - w[2])
    total = a_max * brake / share
    now = math.sqrt(2.0 * total * max(dist - clearance, 0.0)) - u
    return _half_space(dist - clearance - u * dt, u, now, 0.5 * (a_max / share) * dt * dt,
                       share, total, dt, gamma)


@_jit
def _nearest(p, others, valid, radius, count, dist, taken, out):
    """barriers.nearest of one UAV: the indices of the `count` nearest valid others within
    radius into out (ties by index, as a stable sort); returns how many are real."""
    m = others.shape[0]
    for j in range(m):
        d0, d1, d2 = others[j, 0] - p[0], others[j, 1] - p[1], others[j, 2] - p[2]
        dist[j] = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        taken[j] = not (valid[j] and dist[j] < radius)
    real = 0
    for slot in range(count):
        best = -1
        for j in range(m):
            if not taken[j] and (best < 0 or dist[j] < dist[best]):
                best = j
        if best < 0:
            break
        taken[best] = True
        out[slot] = best
        real += 1
    return real


@_jit
def barrier_rows_kernel(p, v, flying, uavs, h_kind, h_anchor, h_rot, h_radius, h_major,
                        h_exit_c, h_exit_n, t_kind, t_anchor, t_rot, t_radius, t_major, has_next,
                        entry_c, entry_n, obs_p, obs_v, n_obs, n_pairs, obs_clearance,
                        pair_clearance, radius, dt, v_max, margin, a_max, brake, gamma,
                        unused):
    """filter.barrier_rows of the flying UAVs `uavs` (R,) (flat indices into (B, N); their
    corridors' fields, has_next and entry planes as rows (R, ...)): g (R, K, 3), h (R, K)
    in its row order (walls, entry, n_obs obstacles, n_pairs pairs)."""
    n = p.shape[1]
    m = obs_p.shape[1]
    rows = 3 + n_obs + n_pairs
    g = np.zeros((len(uavs), rows, 3))
    h = np.full((len(uavs), rows), unused)
    scratch = np.empty(3)
    dist = np.empty(max(m, n))
    taken = np.empty(max(m, n), dtype=np.bool_)
    pick = np.empty(max(n_obs, n_pairs), dtype=np.int64)
    valid = np.ones(max(m, n), dtype=np.bool_)
    for r in range(len(uavs)):
        b, i = uavs[r] // n, uavs[r] % n
        pi, vi = p[b, i], v[b, i]
        h[r, 0] = _wall_row(pi, vi, h_kind[r], h_anchor[r], h_rot[r], h_radius[r], h_major[r],
                            dt, margin, a_max, brake, gamma, g[r, 0], scratch)
        ahead = ((pi[0] + vi[0] * dt - h_exit_c[r, 0]) * h_exit_n[r, 0]
                 + (pi[1] + vi[1] * dt - h_exit_c[r, 1]) * h_exit_n[r, 1]
                 + (pi[2] + vi[2] * dt - h_exit_c[r, 2]) * h_exit_n[r, 2])
        if has_next[r] and ahead > -v_max * dt:
            h[r, 1] = _wall_row(pi, vi, t_kind[r], t_anchor[r], t_rot[r], t_radius[r],
                                t_major[r], dt, margin, a_max, brake, gamma, g[r, 1],
                                scratch)
        en = entry_n[r]
        u = -_dot(en, vi)
        now = ((pi[0] - entry_c[r, 0]) * en[0] + (pi[1] - entry_c[r, 1]) * en[1]
               + (pi[2] - entry_c[r, 2]) * en[2]) - margin
        for d in range(3):
            g[r, 2, d] = -en[d]
        bk = a_max * brake
        h[r, 2] = _half_space(now - u * dt, u, math.sqrt(2.0 * bk * max(now, 0.0)) - u,
                              0.5 * a_max * dt * dt, 1.0, bk, dt, gamma)
        if n_obs:
            real = _nearest(pi, obs_p[b], valid, radius, n_obs, dist, taken, pick)
            for s in range(real):
                h[r, 3 + s] = _relative_row(pi, vi, obs_p[b, pick[s]], obs_v[b, pick[s]],
                                            obs_clearance, dt, a_max, brake, 1.0, gamma,
                                            g[r, 3 + s])
        if n_pairs:
            for j in range(n):
                valid[j] = flying[b, j] and j != i
            real = _nearest(pi, p[b], valid, radius, n_pairs, dist, taken, pick)
            for j in range(n):
                valid[j] = True
            for s in range(real):
                h[r, 3 + n_obs + s] = _relative_row(
                    pi, vi, p[b, pick[s]], v[b, pick[s]], pair_clearance, dt, a_max,
                    brake, 0.5, gamma, g[r, 3 + n_obs + s])
    return g, h
