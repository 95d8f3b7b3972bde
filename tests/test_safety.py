"""The safety filter (mjcorridor.safety): forward invariance in kinematic mode, a safe action
left alone, the vectorised QP against reference solvers and a plain loop, determinism,
infeasible states counted without NaN, SafetyConfig's checks."""

from dataclasses import replace
from itertools import combinations

import numpy as np
import pytest

import mjcorridor as mjc
from mjcorridor.geometry import Cylinder, PartialTorus
from mjcorridor.routes import Route
from mjcorridor.safety import SafePolicy, SafetyFilter, safe_set, solve
from mjcorridor.safety.qp import violation

A, V, DT = 0.3, 1.5, 1.0
LONG = Route((Cylinder(np.array([100.0, 0.0, 12.0]), np.array([1.0, 0.0, 0.0]), 2.0, 200.0),))


def _config(mode="cbf", static=0):
    return mjc.EnvConfig(safety=mjc.SafetyConfig(mode=mode),
                         obstacles=mjc.ObstacleConfig(static=static))


def safe_start(batch, rng, static=0):
    """Random states inside the certified safe set (safety.safe_set): UAVs >= 1 apart
    within 1.2 of the axis, 5 to 60 along it, flying along it at up to v_max with lateral
    speed below 0.1; static obstacles >= 2 from every UAV. A UAV outside the set has its
    velocity halved until it is inside (at rest, every UAV is)."""
    b, n = batch.num_worlds, batch.num_uavs
    pos = np.zeros((b, n, 3))
    obst = np.zeros((b, static, 3))
    for w in range(b):
        points = []
        while len(points) < n + static:
            r, phi = 1.2 * np.sqrt(rng.uniform()), rng.uniform(0, 2 * np.pi)
            p = np.array([rng.uniform(5, 60), r * np.cos(phi), 12 + r * np.sin(phi)])
            gap = 1.0 if len(points) < n else 2.0
            if all(np.linalg.norm(p - q) >= gap for q in points):
                points.append(p)
        pos[w], obst[w] = points[:n], np.reshape(points[n:], (static, 3))
    vel = np.zeros((b, n, 3))
    vel[..., 0] = rng.uniform(0, V, (b, n))
    vel[..., 1:] = rng.uniform(-0.05, 0.05, (b, n, 2))
    extra = {"obstacle_positions": obst} if static else {}
    safety = mjc.SafetyConfig(mode="cbf")
    while True:
        batch.set_state(positions=pos, velocities=vel, **extra)
        outside = ~safe_set(batch, safety)
        if not outside.any():
            return
        vel[outside] *= 0.5


def adversarial(batch, rng):
    """Nominal actions: half uniform at random, half full thrust at the nearest neighbour,
    at the wall or backwards (chosen per UAV)."""
    b, n = batch.num_worlds, batch.num_uavs
    act = rng.uniform(0, 1, (b, n, 3))
    p = np.asarray(batch.positions)
    d = np.linalg.norm(p[:, :, None] - p[:, None], axis=-1) + np.eye(n) * 1e9
    toward = p[np.arange(b)[:, None], d.argmin(axis=2)] - p
    out = p.copy()
    out[..., 0] = 0.0
    out[..., 2] -= 12.0
    back = np.zeros_like(p)
    back[..., 0] = -1.0
    pick = rng.integers(0, 3, (b, n))[..., None]
    aim = np.where(pick == 0, toward, np.where(pick == 1, out, back))
    accel = A * aim / np.maximum(np.linalg.norm(aim, axis=-1, keepdims=True), 1e-12)
    bad = mjc.kinematics.acceleration_to_action(accel, A)
    return np.where((rng.uniform(size=(b, n)) < 0.5)[..., None], act, bad)


LOSSES = (mjc.COLLIDED, mjc.BREACHED, mjc.OBSTACLE)


def flown(worlds, steps, seed, static=3, sensing=6.0):
    cfg = replace(_config(static=static), observation=mjc.ObservationConfig(
        sensing_radius=sensing))
    batch = mjc.CorridorBatch(worlds, 12, route=LONG, seed=seed, config=cfg)
    batch.reset(seed=seed)
    rng = np.random.default_rng(seed)
    safe_start(batch, rng, static)
    filt = SafetyFilter(cfg)
    uav_steps = changed = infeasible = 0
    for _ in range(steps):
        flying = batch.status == mjc.FLYING
        res = filt(batch, adversarial(batch, rng))
        uav_steps += int(flying.sum())
        changed += int(res.changed.sum())
        infeasible += int(res.infeasible.sum())
        batch.step(res.actions)
        if np.isin(batch.status, LOSSES).any():      # the claim is already refuted
            break
    counts = {name: int((batch.status == code).sum())
              for code, name in enumerate(mjc.STATUS_NAMES)}
    return uav_steps, changed, infeasible, counts


@pytest.mark.parametrize("sensing", [11.0, 6.0])
def test_forward_invariance_over_100k_uav_steps(sensing):
    """From random states of the safe set, under random and adversarial actions: no
    collision, breach or obstacle hit. With the sensing radius the proof assumes (>= 10.95:
    every pair that can meet within a step is sensed) no UAV ever leaves the safe set; at
    the default 6 a pair closing head-on can first be sensed already outside it (counted
    infeasible, a few in 10^5 UAV-steps; docs/safety.md, assumptions)."""
    uav_steps, changed, infeasible, counts = flown(64, 131, seed=29, sensing=sensing)
    assert uav_steps >= 100_000
    assert changed > 0.1 * uav_steps          # the adversary really was pushing
    assert counts["collided"] == counts["breached"] == counts["obstacle"] == 0, counts
    assert infeasible <= (0 if sensing >= 10.95 else 1e-4 * uav_steps), infeasible


def test_unfiltered_adversary_does_lose_uavs():
    cfg = _config(mode="none")
    batch = mjc.CorridorBatch(8, 12, route=LONG, seed=3, config=cfg)
    batch.reset(seed=3)
    rng = np.random.default_rng(3)
    safe_start(batch, rng)
    for _ in range(20):
        batch.step(SafetyFilter(cfg)(batch, adversarial(batch, rng)).actions)
    assert np.isin(batch.status, (mjc.COLLIDED, mjc.BREACHED)).sum() > 10


def test_safe_action_is_left_unchanged():
    batch = mjc.CorridorBatch(2, 3, route=LONG, seed=0, config=_config())
    batch.reset(seed=0)
    pos = np.array([[10.0, 0, 12], [20.0, 0, 12], [30.0, 0, 12]])
    vel = np.tile([0.5, 0.0, 0.0], (3, 1))
    batch.set_state(positions=np.stack([pos, pos]), velocities=np.stack([vel, vel]))
    actions = np.random.default_rng(1).uniform(0, 1, (2, 3, 3))
    actions[..., 0] *= 0.1                            # gentle: nowhere near any barrier
    res = SafetyFilter(batch.config)(batch, actions)
    assert np.array_equal(res.actions, actions)
    assert not res.changed.any() and not res.infeasible.any()
    assert np.all(res.correction == 0.0)


def _world_to_action(batch, accel):
    """Actions (B, N, 3) whose world-frame accelerations are `accel` (B, N, 3)."""
    local = batch.packed_routes.local(batch.current_corridor)
    std = np.einsum("...ij,...j->...i", local.rotation, accel)
    return mjc.kinematics.acceleration_to_action(std, A)


ARC = Route((PartialTorus(np.array([0.0, 0.0, 12.0]), np.array([0.0, 0.0, 1.0]),
                          np.array([10.0, 0.0, 12.0]), np.array([0.0, 10.0, 12.0]), 2.0),))
"""A quarter torus, major radius 10, tube radius 2, flown counter-clockwise about z."""


def test_a_lone_uav_at_rest_on_the_wall_margin_is_not_frozen():
    """At rest on the outer wall's margin of a torus, half way round, with a nominal action
    that thrusts forward (along the tangent) and outward: every blend of it with the brake
    (0 at rest) is refused, so is its along-flow part (a straight step off a curved wall),
    and the brake is certified (it stays put). The filter flies a certified action with the
    nominal's progress along the flow and a pull inward instead of the brake, and over 20
    steps of the same nominal the UAV moves on round the arc and never breaches."""
    batch = mjc.CorridorBatch(1, 1, route=ARC, seed=0, config=_config())
    batch.reset(seed=0)
    out = np.array([np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0])
    ahead = np.array([-out[1], out[0], 0.0])
    rim = 10.0 + 2.0 - batch.config.safety.margin - 1e-9
    batch.set_state(positions=(np.array([0.0, 0.0, 12.0]) + rim * out)[None, None],
                    velocities=np.zeros((1, 1, 3)))
    assert safe_set(batch).all()
    nominal = _world_to_action(batch, (0.2 * ahead + 0.2 * out)[None, None])
    filt = SafetyFilter(batch.config)
    res = filt(batch, nominal)
    accel = mjc.kinematics.action_to_acceleration(res.actions, A)
    local = batch.packed_routes.local(batch.current_corridor)
    world = np.einsum("...ji,...j->...i", local.rotation, accel)[0, 0]
    assert res.changed[0, 0] and not res.fallback[0, 0] and not res.infeasible[0, 0]
    assert world @ ahead > 0.1 and world @ out < 0.0          # on along the flow, inward
    for _ in range(20):
        res = filt(batch, nominal)
        assert not res.infeasible.any()
        batch.step(res.actions)
    assert batch.status[0, 0] == mjc.FLYING
    p = batch.positions[0, 0]
    assert np.degrees(np.arctan2(p[1], p[0])) > 45.0 + 10.0   # moved on round the arc


def test_followers_in_line_at_v_max_closer_than_their_braking_path_keep_their_actions():
    """Two UAVs in line on the axis, 4 apart (each one's braking path is 3.75 long: the
    whole-path condition wants about 7.2), both at v_max along the flow and both holding
    their velocity: every braking step of the one behind stays D behind the same step of the
    one ahead, so both are in the safe set and the filter leaves both actions unchanged,
    step after step."""
    batch = mjc.CorridorBatch(1, 2, route=LONG, seed=0, config=_config())
    batch.reset(seed=0)
    batch.set_state(positions=np.array([[[50.0, 0.0, 12.0], [54.0, 0.0, 12.0]]]),
                    velocities=np.tile([V, 0.0, 0.0], (1, 2, 1)))
    hold = _world_to_action(batch, np.zeros((1, 2, 3)))
    filt = SafetyFilter(batch.config)
    for _ in range(10):
        assert safe_set(batch).all()
        res = filt(batch, hold)
        assert np.array_equal(res.actions, hold) and not res.changed.any()
        batch.step(res.actions)
    np.testing.assert_allclose(batch.positions[0, :, 0], [65.0, 69.0])


def _random_rows(rng, count, k=4):
    g = rng.normal(size=(count, k, 3))
    h = rng.uniform(-0.1, 0.2, (count, k))
    v = rng.normal(size=(count, 3)) * 0.5
    a0 = rng.normal(size=(count, 3)) * 0.4
    return a0, g, h, v


def _enumerated(a0, g, h):
    """The exact minimiser of |a - a0| over {g a <= h} by trying every active set of up to
    three planes (a plain, slow, obviously correct reference); None when infeasible."""
    best = None
    for size in range(4):
        for act in combinations(range(len(h)), size):
            if size:
                ga = g[list(act)]
                try:
                    lam = np.linalg.solve(ga @ ga.T, ga @ a0 - h[list(act)])
                except np.linalg.LinAlgError:
                    continue
                if np.any(lam < -1e-12):
                    continue
                a = a0 - ga.T @ lam
            else:
                a = a0
            if np.all(g @ a <= h + 1e-9) and (best is None or np.linalg.norm(a - a0)
                                               < np.linalg.norm(best - a0)):
                best = a
    return best


def test_qp_matches_active_set_enumeration():
    rng = np.random.default_rng(5)
    a0, g, h, v = _random_rows(rng, 200)
    safety = mjc.SafetyConfig(mode="cbf", iterations=3000)
    big = 1e6                                  # balls far away: a pure polytope QP
    got, bad = solve(a0, mjc.safety.barriers.Rows(g, h, np.ones(4, int)), np.zeros_like(v),
                     safety, big, big, DT)
    checked = 0
    for r in range(len(a0)):
        ref = _enumerated(a0[r], g[r], h[r])
        if ref is not None and not bad[r]:
            np.testing.assert_allclose(got[r], ref, atol=1e-6)
            checked += 1
    assert checked > 150


def test_qp_matches_clarabel():
    clarabel = pytest.importorskip("clarabel", reason="clarabel not installed: the reference "
                                   "QP check against it is skipped (enumeration still runs)")
    sparse = pytest.importorskip("scipy.sparse")
    rng = np.random.default_rng(6)
    a0, g, h, v = _random_rows(rng, 150)
    got, bad = solve(a0, mjc.safety.barriers.Rows(g, h, np.ones(4, int)), v,
                     mjc.SafetyConfig(mode="cbf", iterations=3000), A, V, DT)
    checked = missed = 0
    for r in range(len(a0)):
        cone = np.vstack([np.zeros(3), -np.eye(3)])
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        sol = clarabel.DefaultSolver(
            sparse.csc_matrix(2 * np.eye(3)), -2 * a0[r],
            sparse.csc_matrix(np.vstack([g[r], cone, cone])),
            np.concatenate([h[r], [A, 0, 0, 0], [V, *v[r]]]),
            [clarabel.NonnegativeConeT(4), clarabel.SecondOrderConeT(4),
             clarabel.SecondOrderConeT(4)], settings).solve()
        if str(sol.status) == "Solved":
            missed += bool(bad[r])       # Dykstra too slow to reach TOLERANCE (reported)
            if not bad[r]:
                np.testing.assert_allclose(got[r], np.array(sol.x), atol=1e-4)
                checked += 1
        else:
            assert bad[r] and np.all(np.isfinite(got[r]))
    assert checked > 30 and missed <= 0.05 * checked


def test_vectorised_solve_equals_plain_loop():
    rng = np.random.default_rng(7)
    a0, g, h, v = _random_rows(rng, 40)
    safety = mjc.SafetyConfig(mode="cbf")
    rows = mjc.safety.barriers.Rows(g, h, np.array([1, 2, 3, 3]))
    got, bad = solve(a0, rows, v, safety, A, V, DT)
    for r in range(len(a0)):
        one, one_bad = solve(a0[r:r + 1], mjc.safety.barriers.Rows(g[r:r + 1], h[r:r + 1],
                                                                      rows.group),
                             v[r:r + 1], safety, A, V, DT)
        np.testing.assert_allclose(one[0], got[r], atol=1e-9)
        assert one_bad[0] == bad[r]
    assert np.all(violation(got[~bad], g[~bad], h[~bad], v[~bad], A, V, DT) <= 1e-9)


@pytest.mark.parametrize("mode", ["cbf", "rta"])
def test_filter_is_deterministic(mode):
    cfg = _config(mode=mode, static=3)
    runs = []
    for _ in range(2):
        batch = mjc.CorridorBatch(4, 12, route=LONG, seed=11, config=cfg)
        batch.reset(seed=11)
        rng = np.random.default_rng(11)
        safe_start(batch, rng, 3)
        filt, out = SafetyFilter(cfg), []
        for _ in range(8):
            res = filt(batch, adversarial(batch, rng))
            out.append(res.actions)
            batch.step(res.actions)
        runs.append(np.stack(out))
    assert np.array_equal(runs[0], runs[1])


def test_hopeless_state_is_counted_infeasible_not_nan():
    batch = mjc.CorridorBatch(1, 2, route=LONG, seed=0, config=_config())
    batch.reset(seed=0)
    batch.set_state(positions=np.array([[[10.0, 1.8, 12.0], [20.0, 0.0, 12.0]]]),
                    velocities=np.array([[[0.0, 1.5, 0.0], [0.0, 0.0, 0.0]]]))
    res = SafetyFilter(batch.config)(batch, np.full((1, 2, 3), 0.5))
    assert res.infeasible[0, 0] and not res.infeasible[0, 1]
    assert np.all(np.isfinite(res.actions)) and np.all((res.actions >= 0) & (res.actions <= 1))


def test_safe_policy_wraps_any_policy():
    batch = mjc.CorridorBatch(2, 5, route="cttc", seed=2, config=_config())
    obs, _ = batch.reset(seed=2)
    policy = SafePolicy(mjc.ScriptedPolicy(batch.config), batch)
    act = policy.act(obs)
    assert act.shape == (2, 5, 3) and policy.last is not None
    with pytest.raises(ValueError, match="whole observation"):
        policy.act({k: v[0] for k, v in obs.items()})


@pytest.mark.parametrize("field,value", [("mode", "cbff"), ("gamma", 0.0), ("gamma", 1.5),
                                         ("brake", -1.0), ("margin", float("nan")),
                                         ("max_pairs", -1), ("iterations", 0), ("hold", 1.5)])
def test_safety_config_refuses_bad_fields(field, value):
    with pytest.raises(ValueError, match=f"SafetyConfig.{field}"):
        mjc.SafetyConfig(**{field: value})


def test_envconfig_safety_defaults_to_none_and_is_checked():
    assert mjc.EnvConfig().safety.mode == "none"
    with pytest.raises(ValueError, match="EnvConfig.safety"):
        mjc.EnvConfig(safety="cbf")


@pytest.mark.parametrize("mode", ["cbf", "rta"])
def test_a_batch_with_a_safety_config_flies_the_filtered_actions(mode):
    """EnvConfig.safety inside the step: the batch flies what the filter returns (the same
    trajectory as stepping with the filter's actions by hand) and reports it in info."""
    config = mjc.EnvConfig(safety=mjc.SafetyConfig(mode=mode))
    filtered = mjc.CorridorBatch(4, 5, "cttc", seed=2, config=config)
    by_hand = mjc.CorridorBatch(4, 5, "cttc", seed=2)
    filtered.reset()
    by_hand.reset()
    guard = SafetyFilter(config)
    rng = np.random.default_rng(0)
    changed = 0
    for _ in range(25):
        actions = rng.random((4, 5, 3))
        safe = guard(by_hand, actions)
        _, _, _, _, info = filtered.step(actions)
        by_hand.step(safe.actions)
        np.testing.assert_array_equal(filtered.positions, by_hand.positions)
        assert sorted(info["safety"]) == ["changed", "correction", "infeasible", "recovering"]
        np.testing.assert_array_equal(info["safety"]["changed"], safe.changed)
        changed += int(info["safety"]["changed"].sum())
    assert changed > 0


def test_the_pettingzoo_env_reports_the_filters_interventions():
    config = mjc.EnvConfig(safety=mjc.SafetyConfig(mode="cbf"))
    env = mjc.parallel_env(route="cttc", num_uavs=4, config=config)
    env.reset(seed=1)
    seen = set()
    for _ in range(10):
        if not env.agents:
            break
        _, _, _, _, infos = env.step({a: np.array([1.0, 0.5, 0.0]) for a in env.agents})
        for agent_info in infos.values():
            assert {"safety_changed", "safety_correction", "safety_infeasible",
                    "safety_recovering"} <= set(agent_info)
            seen.add(agent_info["safety_changed"])
    assert True in seen
