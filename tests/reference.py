"""A slow, obvious per-UAV implementation of one env step, to test the vectorised one."""

import math

import numpy as np

from mjcorridor.batch import ARRIVED, BREACHED, COLLIDED, FLYING
from mjcorridor.geometry import TORUS


def swept_min_distance(p0i, p1i, p0j, p1j, samples=20001):
    t = np.linspace(0.0, 1.0, samples)[:, None]
    return np.min(np.linalg.norm((p0i + t * (p1i - p0i)) - (p0j + t * (p1j - p0j)), axis=1))


def reference_step(routes, pos, vel, status, index, actions, cfg):
    """Returns new pos, vel, status, index, reward terms (dicts of (B, N)), and the set of
    (b, i, j) pairs whose swept distance is within 1e-6 of d_safe (ambiguous)."""
    lim, rw = cfg.limits, cfg.rewards
    b_count, n = status.shape
    pos1, vel1 = pos.copy(), vel.copy()
    status1, index1 = status.copy(), index.copy()
    terms = {k: np.zeros((b_count, n)) for k in
             ("arrival", "exit", "breach", "collision", "time", "liability")}
    ambiguous = set()
    for b in range(b_count):
        flying = [i for i in range(n) if status[b, i] == FLYING]
        for i in flying:
            c = routes[b].corridors[index[b, i]]
            rho, theta, phi = (actions[b, i, 0] * lim.a_max, actions[b, i, 1] * math.pi,
                               (2 * actions[b, i, 2] - 1) * math.pi)
            a = c.from_standard_vectors([rho * math.sin(theta) * math.cos(phi),
                                         rho * math.sin(theta) * math.sin(phi),
                                         rho * math.cos(theta)])
            v = vel[b, i] + a * lim.dt
            speed = np.linalg.norm(v)
            if speed > lim.v_max:
                v = v * lim.v_max / speed
            vel1[b, i] = v
            pos1[b, i] = pos[b, i] + (vel[b, i] + v) / 2 * lim.dt
        partners = {i: 0 for i in flying}
        pairs = 0
        for x in flying:
            for y in flying:
                if y <= x:
                    continue
                d = swept_min_distance(pos[b, x], pos1[b, x], pos[b, y], pos1[b, y])
                if abs(d - lim.d_safe) < 1e-6:
                    ambiguous.add((b, x, y))
                if d < lim.d_safe:
                    partners[x] += 1
                    partners[y] += 1
                    pairs += 1
        for i in flying:
            c = routes[b].corridors[index[b, i]]
            terms["time"][b, i] = rw.time
            if partners[i]:
                status1[b, i] = COLLIDED
                terms["collision"][b, i] = rw.collision
            elif c.crosses_exit(pos[b, i], pos1[b, i]):
                if index[b, i] == len(routes[b]) - 1:
                    status1[b, i] = ARRIVED
                    terms["arrival"][b, i] = rw.arrival
                else:
                    index1[b, i] += 1
                    terms["exit"][b, i] = rw.exit
            elif not c.contains(pos1[b, i]):
                status1[b, i] = BREACHED
                terms["breach"][b, i] = rw.breach
            if status1[b, i] != ARRIVED:
                terms["liability"][b, i] = rw.liability * (pairs - partners[i])
        for i in range(n):
            if status[b, i] != FLYING:
                pos1[b, i], vel1[b, i] = pos[b, i], vel[b, i]
    return pos1, vel1, status1, index1, terms, ambiguous


def reference_observation(routes, pos, vel, status, index, cfg):
    """Own-state vectors and neighbour tokens with plain loops."""
    oc, lim = cfg.observation, cfg.limits
    b_count, n = status.shape
    own = np.zeros((b_count, n, 20))
    tokens = np.zeros((b_count, n, oc.max_neighbors, 7))
    mask = np.zeros((b_count, n, oc.max_neighbors), dtype=np.int8)

    def shape_vec(c):
        if c.kind == TORUS:
            return [0, 1, c.radius / oc.radius_scale, c.major / oc.major_scale,
                    c.mu / (math.pi / 2)]
        return [1, 0, c.radius / oc.radius_scale, c.length / oc.length_scale, 0]

    for b in range(b_count):
        route = routes[b]
        for i in range(n):
            k = index[b, i]
            c = route.corridors[k]
            last = k == len(route) - 1
            nxt = [0] * 5 if (last or not oc.lookahead) else shape_vec(route.corridors[k + 1])
            own[b, i] = np.concatenate([
                c.to_standard(pos[b, i]) / oc.position_scale,
                c.to_standard_vectors(vel[b, i]) / lim.v_max, shape_vec(c),
                [k == 0, last, c.wall_distance(pos[b, i]) / c.radius,
                 1 - c.progress(pos[b, i])], nxt])
            if status[b, i] != FLYING:
                continue
            seen = []
            for j in range(n):
                d = np.linalg.norm(pos[b, j] - pos[b, i])
                if j != i and status[b, j] == FLYING and d < oc.sensing_radius:
                    seen.append((d, j))
            for slot, (d, j) in enumerate(sorted(seen)[:oc.max_neighbors]):
                tokens[b, i, slot] = np.concatenate([
                    c.to_standard_vectors(pos[b, j] - pos[b, i]) / oc.sensing_radius,
                    c.to_standard_vectors(vel[b, j] - vel[b, i]) / lim.v_max,
                    [d / oc.sensing_radius]])
                mask[b, i, slot] = 1
    return own, tokens, mask
