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
def _inside(x, y, z, kind, anchor, rotation, radius, length, major, mu, margin):
    dx, dy, dz = x - anchor[0], y - anchor[1], z - anchor[2]
    q0 = rotation[0, 0] * dx + rotation[0, 1] * dy + rotation[0, 2] * dz
    q1 = rotation[1, 0] * dx + rotation[1, 1] * dy + rotation[1, 2] * dz
    q2 = rotation[2, 0] * dx + rotation[2, 1] * dy + rotation[2, 2] * dz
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
def _crosses(ax, ay, az, bx, by, bz, center, normal, radius):
    s0 = ((ax - center[0]) * normal[0] + (ay - center[1]) * normal[1]
          + (az - center[2]) * normal[2])
    s1 = ((bx - center[0]) * normal[0] + (by - center[1]) * normal[1]
          + (bz - center[2]) * normal[2])
    if not (s0 < 0.0 and s1 >= 0.0):
        return False
    t = s0 / (s0 - s1)
    hx = ax + t * (bx - ax) - center[0]
    hy = ay + t * (by - ay) - center[1]
    hz = az + t * (bz - az) - center[2]
    return math.sqrt(hx * hx + hy * hy + hz * hz) <= radius


@_jit
def _clip(x):
    return min(max(x, 0.0), 1.0)


@_jit
def _segment_gap(p0x, p0y, p0z, p1x, p1y, p1z, q0x, q0y, q0z, q1x, q1y, q1z):
    d1x, d1y, d1z = p1x - p0x, p1y - p0y, p1z - p0z
    d2x, d2y, d2z = q1x - q0x, q1y - q0y, q1z - q0z
    rx, ry, rz = p0x - q0x, p0y - q0y, p0z - q0z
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
def check_rows(c0, v0, accel, h_kind, h_anchor, h_rot, h_radius, h_length, h_major, h_mu,
               h_exit_c, h_exit_n, t_kind, t_anchor, t_rot, t_radius, t_length, t_major, t_mu,
               t_exit_c, t_exit_n, has_next, here_last, there_last, normal, bound, obstacle,
               obstacle_v, clearance, dt, v_max, a_max, margin, steps, ray):
    """certificate.check for candidates accel (C, R, 3): (wall, obstacle, pair) (C, R)."""
    n_c, n_r = accel.shape[0], accel.shape[1]
    wall = np.ones((n_c, n_r), dtype=np.bool_)
    obst = np.ones((n_c, n_r), dtype=np.bool_)
    pair = np.ones((n_c, n_r), dtype=np.bool_)
    pts = np.empty((steps + 2, 3))
    for ci in range(n_c):
        for r in range(n_r):
            cx, cy, cz = c0[r, 0], c0[r, 1], c0[r, 2]
            vx, vy, vz = v0[r, 0], v0[r, 1], v0[r, 2]
            wx = vx + accel[ci, r, 0] * dt
            wy = vy + accel[ci, r, 1] * dt
            wz = vz + accel[ci, r, 2] * dt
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
                ch = _crosses(ax, ay, az, px, py, pz, h_exit_c[r], h_exit_n[r],
                              h_radius[r] - margin)
                ct = _crosses(ax, ay, az, px, py, pz, t_exit_c[r], t_exit_n[r],
                              t_radius[r] - margin)
                arrive_here = (not moved) and ch and here_last[r]
                enter = (not moved) and ch and (not here_last[r]) and has_next[r]
                now_there = moved or enter
                arrive_there = now_there and ct and there_last[r] and has_next[r]
                if now_there:
                    fine = arrive_there or _inside(px, py, pz, t_kind[r], t_anchor[r], t_rot[r],
                                                   t_radius[r], t_length[r], t_major[r],
                                                   t_mu[r], margin)
                else:
                    fine = arrive_here or _inside(px, py, pz, h_kind[r], h_anchor[r], h_rot[r],
                                                  h_radius[r], h_length[r], h_major[r],
                                                  h_mu[r], margin)
                ok = ok and (done or fine)
                done = done or arrive_here or arrive_there
                moved = now_there
            wall[ci, r] = ok
            sx, sy, sz = pts[steps + 1, 0], pts[steps + 1, 1], pts[steps + 1, 2]
            # step m of the new motion runs along pts[m]-pts[m + 1]: it keeps to the side
            # of the pair's plane of braking step m
            for j in range(normal.shape[1]):
                for m in range(steps + 1):
                    nx, ny, nz = normal[r, j, m, 0], normal[r, j, m, 1], normal[r, j, m, 2]
                    side = max(nx * pts[m, 0] + ny * pts[m, 1] + nz * pts[m, 2],
                               nx * pts[m + 1, 0] + ny * pts[m + 1, 1] + nz * pts[m + 1, 2])
                    if not side <= bound[r, j, m]:
                        pair[ci, r] = False
                        break
                if not pair[ci, r]:
                    break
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
                    obst[ci, r] = False
                    break
    return wall, obst, pair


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
