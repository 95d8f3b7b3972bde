"""The safety filter's certificate (mjcorridor.safety.certificate): its geometry against brute
force, the vectorised check against a plain loop over UAVs on routes with tori and disc
transitions, the brake certified from every state of the safe set, and the RTA switch
state forgotten when a world is auto-reset."""

import numpy as np

import mjcorridor as mjc
from mjcorridor.geometry import Cylinder, segment_crosses_disc
from mjcorridor.kinematics import integrate
from mjcorridor.routes import Route
from mjcorridor.safety import SafetyFilter, safe_set
from mjcorridor.safety.certificate import (
    ROUNDING,
    SPLIT,
    brake,
    braking_distances,
    braking_steps,
    check,
    point_segment_distance,
    segment_distance,
)
from mjcorridor.safety.filter import along_flow, certified_state

LIM = mjc.Limits()
LONG = Route((Cylinder(np.array([100.0, 0.0, 12.0]), np.array([1.0, 0.0, 0.0]), 2.0, 200.0),))


def test_braking_distances_are_the_integrators_own_positions():
    rng = np.random.default_rng(0)
    for speed in [0.0, 0.1, 0.3, 0.31, 1.5, *rng.uniform(0, 1.5, 20)]:
        c, v = np.zeros(3), np.array([speed, 0.0, 0.0])
        along = [0.0]
        for _ in range(6):
            c, v = integrate(c, v, brake(v, LIM), LIM)
            along.append(c[0])
        np.testing.assert_allclose(braking_distances(np.array(speed), LIM), along[:6],
                                   atol=1e-12)
        assert np.linalg.norm(v) < 1e-12                 # at rest after K steps


def test_segment_distance_is_never_above_brute_force_and_reaches_it():
    rng = np.random.default_rng(1)
    p = rng.normal(size=(120, 4, 3))
    p[0::4, 1] = p[0::4, 0]                              # first segment a point
    p[1::4, 3] = p[1::4, 2]                              # second segment a point
    p[2::4, 3] = p[2::4, 2] + (p[2::4, 1] - p[2::4, 0]) * 0.7      # parallel
    x, y = segment_distance(p[:, 0], p[:, 1], p[:, 2], p[:, 3])
    got = np.linalg.norm(x - y, axis=-1)
    s = np.linspace(0, 1, 161)[:, None, None]
    a = p[None, :, 0] + s * (p[None, :, 1] - p[None, :, 0])
    b = p[None, :, 2] + s * (p[None, :, 3] - p[None, :, 2])
    brute = np.min(np.linalg.norm(a[:, None] - b[None], axis=-1), axis=(0, 1))
    assert np.all(got <= brute + 1e-12)
    assert np.all(got >= brute - 0.03)                   # the grid's resolution
    point = rng.normal(size=(100, 3))
    d = point_segment_distance(point, p[:100, 0], p[:100, 1])
    grid = np.min(np.linalg.norm(point[None] - a[:, :100], axis=-1), axis=0)
    assert np.all(d <= grid + 1e-12) and np.all(d >= grid - 0.03)


def _braking(c, v, lim):
    """Where (c, v) is after each braking step, the brake's own steps one by one (K + 1 of
    them: the last at rest), and then the point of rest again."""
    points = [c]
    for _ in range(braking_steps(lim)):
        c, v = integrate(c, v, brake(v, lim), lim)
        points.append(c)
    return [*points, points[-1]]


def _plain_check(batch, accel, margin):
    """The certificate for one candidate acceleration per UAV (B, N, 3), UAV by UAV with the
    route's corridor objects and plain sums (a slow, obvious reference)."""
    lim = batch.config.limits
    b_, n_ = batch.status.shape
    radius = batch.config.observation.sensing_radius
    clear_pair = lim.d_safe + margin
    clear_obs = lim.d_safe + batch.config.obstacles.radius + margin
    p, v = batch.positions, batch.velocities
    out = {k: np.ones((b_, n_), dtype=bool) for k in ("wall", "obstacle", "pair")}
    flying = batch.status == mjc.FLYING
    for b in range(b_):
        corridors = batch.packed_routes.route(b).corridors
        for i in range(n_):
            if not flying[b, i]:
                continue
            c1, v1 = integrate(p[b, i], v[b, i], accel[b, i], lim)
            speed = np.linalg.norm(v1)
            unit = v1 / speed if speed > 0 else np.zeros(3)
            points = [c1 + s * unit for s in braking_distances(np.array(speed), lim)]
            k, moved, ok, prev = int(batch.corridor_index[b, i]), 0, True, p[b, i]
            for q in points:
                cor = corridors[k]
                if segment_crosses_disc(prev, q, cor.exit_center, cor.exit_normal,
                                        cor.radius - margin):
                    if k == len(corridors) - 1:
                        break                              # arrived
                    if moved:
                        ok = False
                        break
                    k, moved, cor = k + 1, 1, corridors[k + 1]
                    if (k == len(corridors) - 1 and segment_crosses_disc(
                            prev, q, cor.exit_center, cor.exit_normal, cor.radius - margin)):
                        break
                if not (cor.contains(q) and cor.wall_distance(q) <= -margin):
                    ok = False
                    break
                prev = q
            out["wall"][b, i] = ok
            stop = points[-1]
            motion = [p[b, i], *points]                   # the step, then the new braking
            for j in range(n_):
                if j == i or not flying[b, j] or np.linalg.norm(p[b, j] - p[b, i]) > radius:
                    continue
                lo, hi = min(i, j), max(i, j)
                paths = [_braking(p[b, u], v[b, u], lim) for u in (lo, hi)]
                for k in range(len(motion) - 1):
                    x, y = segment_distance(paths[0][k], paths[0][k + 1], paths[1][k],
                                            paths[1][k + 1])
                    if i == hi:
                        x, y = y, x
                    gap = np.linalg.norm(y - x)
                    normal = (y - x) / gap
                    own = max(float(v[b, i] @ normal), 0.0) + SPLIT * lim.v_max
                    other = max(-float(v[b, j] @ normal), 0.0) + SPLIT * lim.v_max
                    share = own / (own + other)
                    bound = normal @ x + ROUNDING + share * (gap - clear_pair - 2 * ROUNDING)
                    if max(normal @ motion[k], normal @ motion[k + 1]) > bound:
                        out["pair"][b, i] = False
            for o, w in zip(batch.obstacle_positions[b], batch.obstacle_velocities[b],
                            strict=True):
                if np.linalg.norm(o - p[b, i]) > radius:
                    continue
                o1 = o + w * lim.dt
                steps = np.ceil(speed / (lim.a_max * lim.dt) - 1e-9)
                x, y = segment_distance(p[b, i], c1, o, o1)
                near = [np.linalg.norm(x - y)]
                x, y = segment_distance(c1, stop, o1, o1 + w * (steps + 1) * lim.dt)
                near += [np.linalg.norm(x - y), point_segment_distance(stop, o1, o1 + w * 1e4)]
                if min(near) < clear_obs:
                    out["obstacle"][b, i] = False
    return out


def test_vectorised_check_equals_a_plain_loop_on_routes_with_tori():
    """Random routes of 4 corridors (cylinders and tori) with static and mobile obstacles,
    states reached by flying at random, candidates at random and the brake: the check
    gives the plain loop's verdicts, and both verdicts occur."""
    cfg = mjc.EnvConfig(obstacles=mjc.ObstacleConfig(static=12, mobile=4), safety=mjc.SafetyConfig(
        mode="cbf"))
    batch = mjc.CorridorBatch(6, 6, route=4, seed=4, config=cfg)
    batch.reset(seed=4)
    rng = np.random.default_rng(4)
    obstacles = np.array(batch.obstacle_positions)
    ahead = batch.packed_routes.entry_normal[:, 0, None]               # (B, 1, 3)
    obstacles[:, :4] = (batch.positions[:, :4] + ahead * rng.uniform(0.8, 3.0, (6, 4, 1))
                        + rng.normal(size=(6, 4, 3)) * 0.3)           # in the UAVs' way
    batch.set_state(obstacle_positions=obstacles)
    seen = {k: set() for k in ("wall", "obstacle", "pair")}
    for step in range(24):
        flying = batch.status == mjc.FLYING
        if not flying.any():
            break
        accel = rng.normal(size=flying.shape + (3,)) * LIM.a_max
        if step % 3 == 2:
            accel = brake(np.asarray(batch.velocities), LIM)
        state, sel = certified_state(batch, cfg.safety)
        got = check(state, accel.reshape(-1, 3)[sel][None], LIM, cfg.safety.margin)
        want = _plain_check(batch, accel, cfg.safety.margin)
        for name in seen:
            np.testing.assert_array_equal(getattr(got, name)[0], want[name].ravel()[sel],
                                          err_msg=f"{name} at step {step}")
            seen[name] |= set(want[name].ravel()[sel].tolist())
        batch.step(SafetyFilter(cfg)(batch, rng.uniform(0, 1, flying.shape + (3,))).actions)
    assert all(s == {True, False} for s in seen.values()), seen


def random_pairs(seed, worlds=4, uavs=10):
    """A batch on LONG with UAVs packed within 1.7 of the axis, 40 to 60 along it (most
    pairs sensed), at random velocities up to v_max, mostly along the flow and some of them
    back against it."""
    cfg = mjc.EnvConfig(safety=mjc.SafetyConfig(mode="cbf"))
    batch = mjc.CorridorBatch(worlds, uavs, route=LONG, seed=seed, config=cfg)
    batch.reset(seed=seed)
    rng = np.random.default_rng(seed)
    r, phi = 1.7 * np.sqrt(rng.uniform(size=(worlds, uavs))), rng.uniform(0, 2 * np.pi,
                                                                            (worlds, uavs))
    pos = np.stack([rng.uniform(40, 60, (worlds, uavs)), r * np.cos(phi),
                    12 + r * np.sin(phi)], axis=-1)
    vel = np.concatenate([rng.uniform(-0.5, 1.5, (worlds, uavs, 1)),
                          rng.uniform(-0.3, 0.3, (worlds, uavs, 2))], axis=-1)
    vel *= np.minimum(1.0, LIM.v_max / np.linalg.norm(vel, axis=-1, keepdims=True))
    batch.set_state(positions=pos, velocities=vel)
    return batch, rng


def test_time_indexed_pair_check_equals_a_plain_loop_on_random_pairs():
    """Dense random pairs: the pair verdicts of random candidates, the brake and holding the
    velocity equal the plain loop's (the braking steps of the same time index, plane by
    plane), both verdicts occur, and the planes of each pair leave the clearance between
    the two UAVs' sides (normals opposite, bounds summing to at most -D)."""
    seen = set()
    for seed in range(5):
        batch, rng = random_pairs(seed)
        cfg = batch.config
        state, sel = certified_state(batch, cfg.safety)
        v = np.asarray(batch.velocities)
        for accel in (rng.normal(size=v.shape) * LIM.a_max, brake(v, LIM), np.zeros_like(v)):
            got = check(state, accel.reshape(-1, 3)[sel][None], LIM, cfg.safety.margin)
            want = _plain_check(batch, accel, cfg.safety.margin)
            np.testing.assert_array_equal(got.pair[0], want["pair"].ravel()[sel])
            seen |= set(want["pair"].ravel().tolist())
        n = batch.num_uavs
        normal = state.normal.reshape(batch.num_worlds, n, n, -1, 3)
        bound = state.bound.reshape(batch.num_worlds, n, n, -1)
        np.testing.assert_array_equal(normal, -np.swapaxes(normal, 1, 2))
        sensed = np.linalg.norm(normal, axis=-1) > 0.0
        total = (bound + np.swapaxes(bound, 1, 2))[sensed]
        assert len(total) and np.all(total <= -(LIM.d_safe + cfg.safety.margin) + 1e-12)
    assert seen == {True, False}


def test_along_flow_candidates_equal_a_plain_loop_on_routes_with_tori():
    """The two along-flow candidates of every flying UAV, on random routes of cylinders and
    tori, equal a plain computation from the corridor objects: the wanted action's component
    along the axis or the torus tangent (the axis x the radial direction), and that plus
    a_max x (the centre-line point - p) / r, clipped to a_max."""
    cfg = mjc.EnvConfig(safety=mjc.SafetyConfig(mode="cbf"))
    batch = mjc.CorridorBatch(6, 6, route=4, seed=12, config=cfg)
    batch.reset(seed=12)
    rng = np.random.default_rng(12)
    kinds = set()
    for _ in range(30):
        batch.step(SafetyFilter(cfg)(batch, rng.uniform(0, 1, (6, 6, 3))).actions)
        state, sel = certified_state(batch, cfg.safety)
        wanted = rng.normal(size=(len(sel), 3)) * LIM.a_max
        along, both = along_flow(state, wanted, LIM)
        for row, flat in enumerate(sel):
            b, i = divmod(int(flat), batch.num_uavs)
            cor = batch.packed_routes.route(b).corridors[batch.corridor_index[b, i]]
            p = batch.positions[b, i]
            if isinstance(cor, Cylinder):
                flow = cor.direction
                centre = cor.anchor + ((p - cor.anchor) @ flow) * flow
            else:
                out = p - cor.anchor - ((p - cor.anchor) @ cor.axis) * cor.axis
                out /= np.linalg.norm(out)
                flow, centre = np.cross(cor.axis, out), cor.anchor + cor.major * out
            kinds.add(type(cor).__name__)
            want_along = (wanted[row] @ flow) * flow
            pull = want_along + LIM.a_max * (centre - p) / cor.radius
            pull *= min(1.0, LIM.a_max / np.linalg.norm(pull))
            np.testing.assert_allclose(along[row], want_along, atol=1e-12)
            np.testing.assert_allclose(both[row], pull, atol=1e-12)
    assert kinds == {"Cylinder", "PartialTorus"}


def test_the_brake_is_certified_from_every_state_of_the_safe_set():
    """The invariance lemma, checked on states reached by the filter: wherever a UAV is in
    the safe set, braking keeps it there (and its step is certified)."""
    cfg = mjc.EnvConfig(obstacles=mjc.ObstacleConfig(static=4), safety=mjc.SafetyConfig(
        mode="cbf"))
    batch = mjc.CorridorBatch(8, 8, route="cttc", seed=5, config=cfg)
    batch.reset(seed=5)
    rng = np.random.default_rng(5)
    filt, checked = SafetyFilter(cfg), 0
    for _ in range(40):
        inside = safe_set(batch)
        state, sel = certified_state(batch, cfg.safety)
        verdict = check(state, brake(state.v, LIM)[None], LIM, cfg.safety.margin).all[0]
        np.testing.assert_array_equal(verdict, inside.ravel()[sel])
        checked += int(inside.sum())
        batch.step(filt(batch, rng.uniform(0, 1, inside.shape + (3,))).actions)
    assert checked > 1000


def test_rta_switch_state_resets_with_an_auto_reset_world():
    """World 0's UAVs breach while the recovery controller flies them; the world is reset
    inside the step, and on the next step they fly their policy's (gentle) actions again,
    while world 1's UAV, still in its recovery hold, keeps it."""
    cfg = mjc.EnvConfig(safety=mjc.SafetyConfig(mode="rta"))
    batch = mjc.CorridorBatch(2, 2, route=LONG, seed=6, config=cfg, auto_reset=True)
    batch.reset(seed=6)
    pos = np.array([[[10.0, 1.8, 12.0], [20.0, -1.8, 12.0]],
                    [[10.0, 1.0, 12.0], [40.0, 0.0, 12.0]]])
    vel = np.array([[[0.0, 1.5, 0.0], [0.0, -1.5, 0.0]],
                    [[0.0, 0.3, 0.0], [0.0, 0.0, 0.0]]])
    batch.set_state(positions=pos, velocities=vel)
    outward = mjc.kinematics.acceleration_to_action(np.array([0.3, 0.0, 0.0]), LIM.a_max)
    actions = np.tile(np.array([0.02, 0.5, 0.5]), (2, 2, 1))
    actions[1, 0] = outward          # world 1's first UAV: thrust at the wall (standard x)
    *_, info = batch.step(actions)
    assert info["safety"]["recovering"][0].all() and info["safety"]["recovering"][1, 0]
    assert info["done_worlds"].tolist() == [True, False]
    gentle = np.tile(np.array([0.02, 0.5, 0.5]), (2, 2, 1))
    *_, info = batch.step(gentle)
    assert not info["safety"]["recovering"][0].any()
    assert info["safety"]["recovering"][1, 0]


def test_rta_switch_state_of_other_worlds_survives_a_partial_reset():
    """reset(worlds=[0]) clears world 0's recovery hold only: world 1's UAV, thrusting at the
    wall a step before, is still held by the recovery controller on the next step."""
    cfg = mjc.EnvConfig(safety=mjc.SafetyConfig(mode="rta"))
    batch = mjc.CorridorBatch(2, 2, route=LONG, seed=6, config=cfg)
    batch.reset(seed=6)
    pos = np.array([[[10.0, 1.0, 12.0], [40.0, 0.0, 12.0]],
                    [[10.0, 1.0, 12.0], [40.0, 0.0, 12.0]]])
    vel = np.array([[[0.0, 0.3, 0.0], [0.0, 0.0, 0.0]],
                    [[0.0, 0.3, 0.0], [0.0, 0.0, 0.0]]])
    batch.set_state(positions=pos, velocities=vel)
    outward = mjc.kinematics.acceleration_to_action(np.array([0.3, 0.0, 0.0]), LIM.a_max)
    actions = np.tile(np.array([0.02, 0.5, 0.5]), (2, 2, 1))
    actions[:, 0] = outward
    *_, info = batch.step(actions)
    assert info["safety"]["recovering"][:, 0].all()
    batch.reset(worlds=np.array([0]))
    gentle = np.tile(np.array([0.02, 0.5, 0.5]), (2, 2, 1))
    *_, info = batch.step(gentle)
    assert not info["safety"]["recovering"][0].any()
    assert info["safety"]["recovering"][1, 0]
