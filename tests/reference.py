"""A slow, obvious per-UAV implementation of one env step, to test the vectorised one."""

import math

import numpy as np

from mjcorridor.batch import ARRIVED, BREACHED, COLLIDED, FLYING
from mjcorridor.geometry import TORUS


def assert_same_bits(want, got, where: str = "") -> None:
    """Equal structure, equal bits: arrays of the same dtype and shape with the same bytes
    (so the signs of zeros count, which assert_array_equal does not compare: -0.0 == 0.0)."""
    if isinstance(want, dict):
        assert isinstance(got, dict) and sorted(want) == sorted(got), where
        for key in want:
            assert_same_bits(want[key], got[key], f"{where}/{key}")
    elif isinstance(want, tuple | list):
        assert type(want) is type(got) and len(want) == len(got), where
        for k, (a, b) in enumerate(zip(want, got, strict=True)):
            assert_same_bits(a, b, f"{where}[{k}]")
    elif isinstance(want, np.ndarray):
        np.testing.assert_array_equal(got, want, err_msg=where, strict=True)
        assert want.tobytes() == got.tobytes(), f"{where}: the bits differ (signs of zeros?)"
    else:
        assert want == got, where


def assert_same_episodes(first, *others):
    """Recorded episodes (lists of per-step tuples of arrays or dicts of arrays) are equal
    step by step, bit for bit, and equally long."""
    assert all(len(other) == len(first) for other in others)
    for steps in zip(first, *others, strict=True):
        for items in zip(*steps, strict=True):
            for item in items[1:]:
                if isinstance(items[0], dict):
                    for key in items[0]:
                        np.testing.assert_array_equal(items[0][key], item[key])
                else:
                    np.testing.assert_array_equal(items[0], item)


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


def reference_obstacle_advance(state, rng, dt, substeps=1):
    """One obstacle step with plain loops over worlds, obstacles and substeps, drawing the
    random numbers in the order documented by obstacles.advance. Works on copies; returns
    (path (S+1, B, M, 3), positions, velocities, waypoint, speed)."""
    cfg = state.config
    b_count, m_count = state.positions.shape[:2]
    h = dt / substeps
    pos = state.positions.copy()
    waypoint, speed, vel = state.waypoint.copy(), state.speed.copy(), state.velocities.copy()
    path = np.zeros((substeps + 1, b_count, m_count, 3))
    path[0] = pos
    target = pos.copy()
    if cfg.jitter > 0:
        for b in range(b_count):
            for m in range(cfg.static):
                target[b, m] = state.home[b, m] + cfg.jitter * rng.standard_normal(3)
    for s in range(substeps):
        reached = []
        for b in range(b_count):
            for m in range(m_count):
                if m < cfg.static:
                    frac = (s + 1) / substeps
                    path[s + 1, b, m] = pos[b, m] + frac * (target[b, m] - pos[b, m])
                    continue
                p = path[s, b, m]
                to = waypoint[b, m] - p
                dist = math.sqrt(to @ to)
                if dist <= speed[b, m] * h:
                    path[s + 1, b, m] = waypoint[b, m]
                    reached.append((b, m))
                else:
                    path[s + 1, b, m] = p + to / dist * speed[b, m] * h
        for b, m in reached:
            lo, hi = state.box_low[b], state.box_high[b]
            waypoint[b, m] = lo + (hi - lo) * rng.random(3)
        for b, m in reached:
            speed[b, m] = cfg.speed_min + (cfg.speed_max - cfg.speed_min) * rng.random()
    for b in range(b_count):
        for m in range(cfg.static, m_count):
            to = waypoint[b, m] - path[-1, b, m]
            dist = math.sqrt(to @ to)
            vel[b, m] = to / dist * speed[b, m] if dist > 0 else 0.0
    return path, path[-1].copy(), vel, waypoint, speed


def reference_obstacle_hits(uav_path, flying, obstacle_path, threshold, tolerance=1e-6):
    """UAV-obstacle hits with plain loops and a sampled closest approach per substep.
    Returns hit (B, N), first substep (S where none), first obstacle on it (-1 where none),
    pairs (B, N, M), and the set of (b, i, m) whose distance is within `tolerance` of the
    threshold on some substep (ambiguous for the sampled distance)."""
    steps, b_count, n = uav_path.shape[0] - 1, uav_path.shape[1], uav_path.shape[2]
    m_count = obstacle_path.shape[2]
    hit = np.zeros((b_count, n), dtype=bool)
    substep = np.full((b_count, n), steps)
    obstacle = np.full((b_count, n), -1)
    pairs = np.zeros((b_count, n, m_count), dtype=bool)
    ambiguous = set()
    for b in range(b_count):
        for i in range(n):
            if not flying[b, i]:
                continue
            for s in range(steps):
                for m in range(m_count):
                    d = swept_min_distance(uav_path[s, b, i], uav_path[s + 1, b, i],
                                           obstacle_path[s, b, m], obstacle_path[s + 1, b, m])
                    if abs(d - threshold) < tolerance:
                        ambiguous.add((b, i, m))
                    if d < threshold:
                        pairs[b, i, m] = True
                        if not hit[b, i]:
                            hit[b, i], substep[b, i], obstacle[b, i] = True, s, m
    return hit, substep, obstacle, pairs, ambiguous
