"""The MuJoCo backend: equal to kinematic mode when ideal, physically bounded when not,
contacts and breaches probed on both sides, parking, determinism and finiteness; obstacles
as mocap bodies (same motion as kinematic mode, detect-only contacts on every substep)."""

import dataclasses
import gc
import math
import os
import signal
import time

import mujoco
import numpy as np
import pytest

import mjcorridor as mjc
from mjcorridor import kernels
from mjcorridor.batch import ARRIVED, FLYING, OBSTACLE
from mjcorridor.config import EnvConfig, ObstacleConfig, PhysicsConfig, WeatherConfig
from mjcorridor.events import detect
from mjcorridor.geometry import PartialTorus
from mjcorridor.obstacles import OBSTACLE_ARRAYS
from mjcorridor.physics import (
    PARK_DEPTH,
    PhysicsBackend,
    air_force,
    parking_spots,
    uav_model,
)
from mjcorridor.policies import ScriptedPolicy
from mjcorridor.routes import PackedRoutes, Route, measure
from mjcorridor.scenarios import scenario
from tests.reference import assert_same_episodes

D_SAFE = EnvConfig().limits.d_safe
WORLD = np.array([0])


def backend(num_uavs, physics=None, num_worlds=1):
    cfg = EnvConfig() if physics is None else EnvConfig(physics=physics)
    return PhysicsBackend(num_worlds, num_uavs, cfg)


def start(be, positions, velocities=None):
    """Reset world 0 of `be` to (N, 3) positions and velocities; return them as (1, N, 3)."""
    p = np.asarray(positions, dtype=float)[None]
    v = np.zeros_like(p) if velocities is None else np.asarray(velocities, dtype=float)[None]
    be.reset_worlds(WORLD, p, v)
    return p, v


def noisy_scripted_actions(policy, obs, rng, noise=0.1):
    return np.clip(policy.act(obs) + rng.normal(0.0, noise, obs["self"].shape[:-1] + (3,)),
                   0.0, 1.0)


def test_ideal_physics_equals_kinematic_mode_over_whole_episodes():
    cfg = EnvConfig(physics=PhysicsConfig.ideal())
    kin = mjc.CorridorBatch(2, 5, "cttc", mode="kinematic", seed=7, config=cfg)
    phy = mjc.CorridorBatch(2, 5, "cttc", mode="physics", seed=7, config=cfg)
    obs, _ = kin.reset(seed=7)
    obs_p, _ = phy.reset(seed=7)
    policy, rng = ScriptedPolicy(cfg), np.random.default_rng(1)
    for _ in range(300):
        actions = noisy_scripted_actions(policy, obs, rng)
        obs, r_k, term_k, trunc_k, info_k = kin.step(actions)
        obs_p, r_p, term_p, trunc_p, info_p = phy.step(actions)
        np.testing.assert_allclose(phy.positions, kin.positions, rtol=0, atol=1e-9)
        np.testing.assert_allclose(phy.velocities, kin.velocities, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(phy.status, kin.status)
        np.testing.assert_array_equal(phy.corridor_index, kin.corridor_index)
        np.testing.assert_array_equal(term_p, term_k)
        np.testing.assert_array_equal(trunc_p, trunc_k)
        for name, term in info_k["reward_terms"].items():
            np.testing.assert_allclose(info_p["reward_terms"][name], term, rtol=0, atol=1e-12)
        if not (kin.status == FLYING).any():
            break
    assert not (kin.status == FLYING).any()
    assert (kin.status == ARRIVED).any() and (kin.status != ARRIVED).any()


def test_substep_positions_lie_on_the_constant_acceleration_parabola():
    be = backend(3)  # default: RK4, 20 substeps of 0.05, no lag, drag or wind
    rng = np.random.default_rng(0)
    p, v = start(be, [[0, 0, 0], [3, 0, 0], [0, 3, 0]], rng.uniform(-0.8, 0.8, (3, 3)))
    accel = rng.uniform(-0.17, 0.17, (1, 3, 3))
    path, v1, _ = be.advance(p, v, accel, np.ones((1, 3), bool))
    t = np.linspace(0.0, 1.0, be.substeps + 1)[:, None, None, None]
    np.testing.assert_allclose(path, p + v * t + 0.5 * accel * t * t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(v1, v + accel, rtol=0, atol=1e-12)


def test_force_is_world_frame_whatever_the_uav_orientation():
    be = backend(1)
    p, v = start(be, [[1.0, 2.0, 3.0]])
    w, x, y, z = np.random.default_rng(3).normal(size=4)
    be._state[0, be._uav_cols[0, 3:7]] = np.array([w, x, y, z]) / math.hypot(w, x, y, z)
    accel = np.array([[[0.1, -0.2, 0.15]]])
    _, v1, _ = be.advance(p, v, accel, np.ones((1, 1), bool))
    np.testing.assert_allclose(v1, accel, rtol=0, atol=1e-12)


def test_realistic_preset_lags_kinematic_mode_within_the_bounds_of_lag_and_drag():
    """From rest under a constant command a along x for T steps (speed stays below v_max,
    so the command is a in both modes). A first-order lag tau delays the force
    F = m a (1 - exp(-t/tau)): distance deficit a (tau T - tau^2 (1 - exp(-T/tau))),
    speed deficit a tau (1 - exp(-T/tau)). Inertia-box drag (a sphere of radius r has the
    box side b with b^2 = 12/5 r^2) decelerates by k v^2 with k = rho b^2 / (2 m) and
    v <= a t, which adds at most k a^2 T^4 / 12 to the distance and k a^2 T^3 / 3 to the
    speed deficit."""
    physics = PhysicsConfig.realistic()
    assert physics.lag > 0 and physics.drag > 0 and not any(physics.wind)
    a, steps, tau = EnvConfig().limits.a_max, 4, physics.lag
    assert a * steps < EnvConfig().limits.v_max
    k = physics.drag * (12 / 5) * (D_SAFE / 2) ** 2 / (2 * physics.mass)
    lag_x = a * (tau * steps - tau * tau * (1 - math.exp(-steps / tau)))
    lag_v = a * tau * (1 - math.exp(-steps / tau))
    for drag, extra_x, extra_v in [(0.0, 0.0, 0.0),
                                   (physics.drag, k * a * a * steps**4 / 12,
                                    k * a * a * steps**3 / 3)]:
        be = backend(1, dataclasses.replace(physics, drag=drag))
        p, v = start(be, [[0.0, 0.0, 0.0]])
        for _ in range(steps):
            path, v, _ = be.advance(p, v, np.array([[[a, 0, 0]]]), np.ones((1, 1), bool))
            p = path[-1]
        deficit_x, deficit_v = a * steps**2 / 2 - p[0, 0, 0], a * steps - v[0, 0, 0]
        assert lag_x - 1e-9 <= deficit_x <= lag_x + extra_x + 1e-9
        assert lag_v - 1e-9 <= deficit_v <= lag_v + extra_v + 1e-9
        if drag:
            assert deficit_x > lag_x + 1e-4 and deficit_v > lag_v + 1e-4
        np.testing.assert_allclose(p[0, 0, 1:], 0.0, atol=1e-12)


def test_realistic_episode_departs_from_kinematic_mode():
    cfg = EnvConfig(physics=PhysicsConfig.realistic())
    kin = mjc.CorridorBatch(1, 3, "cc", mode="kinematic", seed=2, config=cfg)
    phy = mjc.CorridorBatch(1, 3, "cc", mode="physics", seed=2, config=cfg)
    obs, _ = kin.reset()
    phy.reset()
    policy = ScriptedPolicy(cfg)
    for _ in range(5):
        actions = policy.act(obs)
        obs, *_ = kin.step(actions)
        phy.step(actions)
    assert np.abs(phy.positions - kin.positions).max() > 0.05


@pytest.mark.parametrize("seed", range(3))
def test_mujoco_contact_iff_centres_closer_than_d_safe(seed):
    direction = np.random.default_rng(seed).normal(size=3)
    direction /= np.linalg.norm(direction)
    be = backend(2)
    for gap, touching in [(D_SAFE - 1e-6, True), (D_SAFE + 1e-6, False)]:
        p, v = start(be, [[1.0, -2.0, 5.0], [1.0, -2.0, 5.0] + gap * direction])
        path, _, contacts = be.advance(p, v, np.zeros((1, 2, 3)), np.ones((1, 2), bool))
        assert contacts.shape == (be.substeps, 1, 2, 2)
        assert contacts[:, 0, 0, 1].all() == touching and contacts[:, 0, 1, 0].all() == touching
        assert not contacts[:, 0, 0, 0].any()
        np.testing.assert_allclose(path, np.broadcast_to(p, path.shape), rtol=0, atol=1e-12)


def test_contacts_equal_a_loop_over_pair_distances_and_push_nobody():
    rng = np.random.default_rng(5)
    n = 6
    be = backend(n, num_worlds=3)
    p = rng.uniform(-0.6, 0.6, (3, n, 3))
    v = rng.uniform(-0.5, 0.5, (3, n, 3))
    be.reset_worlds(np.arange(3), p, v)
    path, v1, contacts = be.advance(p, v, np.zeros_like(p), np.ones((3, n), bool))
    t = np.linspace(0.0, 1.0, be.substeps + 1)[:, None, None, None]
    np.testing.assert_allclose(path, p + v * t, rtol=0, atol=1e-12)  # no contact forces
    np.testing.assert_allclose(v1, v, rtol=0, atol=1e-12)
    expected = np.zeros_like(contacts)
    for s in range(be.substeps):
        for b in range(3):
            for i in range(n):
                for j in range(n):
                    expected[s, b, i, j] = i != j and math.dist(path[s, b, i],
                                                                path[s, b, j]) < D_SAFE
    assert expected.any() and not expected.all()
    np.testing.assert_array_equal(contacts, expected)


def test_substep_breach_check_catches_a_uav_tunnelling_through_a_torus_bend():
    """A straight chord of length 1.5 (one step at v_max) between two points just inside
    the inner wall of a quarter torus (R = 5, r = 2) dips 0.04 out of the tube in the
    middle: the end points are inside, a substep point is outside."""
    major, radius, rho = 5.0, 2.0, 3.05
    torus = PartialTorus([0, 0, 0], [0, 0, 1], [major, 0, 0], [0, major, 0], radius)
    routes = PackedRoutes(1, 1)
    routes.set_route(WORLD, Route((torus,)))
    half = math.asin(0.75 / rho)
    p0 = rho * np.array([math.cos(math.pi / 4 - half), math.sin(math.pi / 4 - half), 0.0])
    p1 = rho * np.array([math.cos(math.pi / 4 + half), math.sin(math.pi / 4 + half), 0.0])
    be = backend(1)
    p, v = start(be, [p0], [p1 - p0])
    flying, index = np.ones((1, 1), bool), np.zeros((1, 1), np.int64)
    path, _, contacts = be.advance(p, v, np.zeros((1, 1, 3)), flying)
    np.testing.assert_allclose(path[-1, 0, 0], p1, atol=1e-12)
    inside = measure(routes.local(index), path).inside[:, 0, 0]
    assert inside[0] and inside[-1] and not inside.all()
    assert not detect(path[[0, -1]], index, flying, routes, D_SAFE).breached[0, 0]
    assert detect(path, index, flying, routes, D_SAFE, contacts).breached[0, 0]


def test_ended_uavs_keep_their_rows_and_are_parked_apart_at_rest():
    be = backend(4, PhysicsConfig.realistic(), num_worlds=2)
    rng = np.random.default_rng(8)
    p = rng.uniform(-1, 1, (2, 4, 3))
    p[:, 1] = p[:, 0]  # UAVs 0 and 1 on the same spot in both worlds
    v = rng.uniform(-0.5, 0.5, (2, 4, 3))
    be.reset_worlds(np.arange(2), p, v)
    ended = np.zeros((2, 4), bool)
    ended[0, 1] = ended[1, 2] = True
    be.park(ended)
    accel = rng.uniform(-0.3, 0.3, (2, 4, 3))
    path, v1, contacts = be.advance(p, v, accel, ~ended)
    np.testing.assert_array_equal(path[:, ended], np.broadcast_to(p[ended], path[:, ended].shape))
    np.testing.assert_array_equal(v1[ended], v[ended])
    assert contacts[0, 1, 0, 1]  # both fly in world 1: they touch
    assert not contacts[:, 0, 1].any()  # UAV 1 of world 0 is parked: it touches nobody
    be.park(ended)
    qpos = be.qpos.reshape(2, 4, 7)
    np.testing.assert_array_equal(qpos[ended, :3], parking_spots(4)[[1, 2]])
    np.testing.assert_array_equal(be.qvel.reshape(2, 4, 6)[ended], 0.0)
    spots = parking_spots(4)
    gaps = np.linalg.norm(spots[:, None] - spots[None], axis=-1) + np.eye(4) * 1e9
    assert gaps.min() > 10 * D_SAFE
    assert spots[:, 2].max() < -1000.0


def test_physics_episodes_are_deterministic_across_batches_and_resets():
    cfg = EnvConfig(physics=PhysicsConfig.realistic())

    def episode(batch):
        obs, _ = batch.reset(seed=11)
        rng, record = np.random.default_rng(4), []
        policy = ScriptedPolicy(cfg)
        while (batch.status == FLYING).any():
            obs, rewards, term, trunc, info = batch.step(noisy_scripted_actions(policy, obs, rng))
            record.append((obs, rewards, term, trunc, info["status"], batch.positions.copy()))
        return record

    first = mjc.CorridorBatch(2, 4, "ctc", mode="physics", config=cfg)
    a, b = episode(first), episode(first)
    c = episode(mjc.CorridorBatch(2, 4, "ctc", mode="physics", config=cfg))
    assert len(a) == len(b) == len(c) > 10
    assert_same_episodes(a, b, c)


@pytest.mark.slow
def test_long_windy_random_run_keeps_mujoco_state_finite():
    physics = dataclasses.replace(PhysicsConfig.realistic(), wind=[0.4, -0.3, 0.2])
    batch = mjc.CorridorBatch(4, 8, "cttc", mode="physics", seed=3, auto_reset=True,
                              config=EnvConfig(physics=physics))
    batch.reset()
    rng = np.random.default_rng(0)
    for _ in range(300):
        batch.step(rng.uniform(size=(4, 8, 3)))
    backend_ = batch._backend
    assert np.isfinite(backend_.qpos).all() and np.isfinite(backend_.qvel).all()
    assert np.isfinite(batch.positions).all() and np.isfinite(batch.velocities).all()


@pytest.mark.parametrize("physics", [PhysicsConfig(), PhysicsConfig.realistic()])
def test_gravity_compensation_holds_a_uav_without_command(physics):
    be = backend(1, physics)
    p, v = start(be, [[2.0, -1.0, 12.0]])
    p0 = p.copy()
    for _ in range(100):
        path, v, _ = be.advance(p, v, np.zeros((1, 1, 3)), np.ones((1, 1), bool))
        p = path[-1]
    assert np.abs(p - p0).max() < 1e-6 and np.abs(v).max() < 1e-6


def test_model_is_compiled_once_per_configuration():
    cfg = EnvConfig()
    m = PhysicsBackend(2, 5, cfg).model
    assert PhysicsBackend(3, 5, cfg).model is m
    assert uav_model(6, cfg.physics, cfg.limits) is not m
    assert m.nbody == 6 and m.nu == 15 and m.nsensordata == 10
    np.testing.assert_allclose(m.geom_size[:, 0], D_SAFE / 2)
    np.testing.assert_allclose(m.body_mass[1:], cfg.physics.mass)
    np.testing.assert_allclose(m.body_gravcomp[1:], 1.0)
    limit = cfg.physics.mass * cfg.limits.a_max
    np.testing.assert_allclose(m.actuator_ctrlrange, np.tile([-limit, limit], (15, 1)))


def test_physics_config_must_fill_one_env_step():
    bad = dataclasses.replace(PhysicsConfig(), substeps=10)
    with pytest.raises(ValueError, match="timestep \\* substeps"):
        PhysicsBackend(1, 2, EnvConfig(physics=bad))
    with pytest.raises(ValueError, match="lag"):
        PhysicsBackend(1, 2, EnvConfig(physics=PhysicsConfig(timestep=1.0, substeps=1,
                                                             lag=0.1)))


def test_thread_count_is_configurable_and_does_not_change_results():
    runs = []
    for threads in (1, 3, 0):
        cfg = EnvConfig(physics=dataclasses.replace(PhysicsConfig.realistic(), threads=threads))
        batch = mjc.CorridorBatch(4, 3, "ct", mode="physics", seed=2, config=cfg)
        assert len(batch._backend._data) == (threads or min(4, os.cpu_count()))  # its MjData
        batch.reset()
        rng = np.random.default_rng(0)
        for _ in range(5):
            batch.step(rng.uniform(size=(4, 3, 3)))
        runs.append((batch.positions.copy(), batch._backend.qpos))
    for positions, qpos in runs[1:]:
        np.testing.assert_array_equal(positions, runs[0][0])
        np.testing.assert_array_equal(qpos, runs[0][1])


@pytest.mark.parametrize("threads", [-1, 1.5, True, "2"])
def test_bad_thread_count_is_refused(threads):
    with pytest.raises(ValueError, match="PhysicsConfig.threads must be an integer >= 0"):
        PhysicsConfig(threads=threads)


def _run_in_fork(child, timeout_s=30.0) -> int:
    """Exit status of child() run in a forked process (-1 if it hung and was killed)."""
    pid = os.fork()
    if pid == 0:                                 # the child
        code = 1
        try:
            code = child()
        finally:
            os._exit(code)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return os.waitstatus_to_exitcode(status)
        time.sleep(0.05)
    os.kill(pid, signal.SIGKILL)
    os.waitpid(pid, 0)
    return -1


@pytest.mark.parametrize("config", [
    EnvConfig(),
    pytest.param(EnvConfig(physics=PhysicsConfig.quadrotor(), backend="numba"),
                 marks=pytest.mark.skipif(not kernels.AVAILABLE, reason="numba")),
], ids=["point", "compiled-quadrotor"])
def test_forked_children_can_drop_and_step_inherited_batches(config):
    """A forked worker (ProcessPoolExecutor) has none of the parent's rollout threads (nor
    the compiled flight's): collecting an inherited batch must not wait for them, and
    stepping one makes new ones."""
    assert (os.cpu_count() or 1) > 1, "needs a rollout thread pool"
    garbage = [mjc.CorridorBatch(3, 3, "c", mode="physics", seed=0, config=config)]
    garbage.append(garbage)                      # a cycle: only the child's gc frees it
    kept = mjc.CorridorBatch(3, 3, "c", mode="physics", seed=0, config=config)
    kept.reset()
    del garbage

    def collect():
        gc.collect()
        return 0

    def step():
        kept.step(np.full((3, 3, 3), 0.5))
        return 0 if np.isfinite(kept.positions).all() else 1

    assert _run_in_fork(collect) == 0
    assert _run_in_fork(step) == 0
    kept.step(np.full((3, 3, 3), 0.5))           # the parent's pool still works


# ------------------------------------------------------------------ obstacles


def obstacle_backend(num_uavs, obstacles, num_worlds=1, physics=None):
    cfg = EnvConfig(obstacles=obstacles, physics=physics or PhysicsConfig())
    return PhysicsBackend(num_worlds, num_uavs, cfg)


def test_ideal_physics_equals_kinematic_mode_over_whole_episodes_with_obstacles():
    preset = scenario("htransrl-l20")
    # nearest-first tokens: the crowd hides the obstacle below until late, so UAVs hit it
    observation = dataclasses.replace(preset.config.observation, obstacle_slots=0)
    cfg = dataclasses.replace(preset.config, physics=PhysicsConfig.ideal(),
                              observation=observation)
    assert cfg.obstacles.static and cfg.obstacles.mobile and cfg.obstacles.jitter > 0
    kin = mjc.CorridorBatch(2, 12, preset.route, mode="kinematic", config=cfg, test=True)
    phy = mjc.CorridorBatch(2, 12, preset.route, mode="physics", config=cfg, test=True)
    kin.reset(seed=7)
    phy.reset(seed=7)
    # static obstacle 0 on the first lane's axis, 4 ahead of the entry: some UAVs hit it
    lane = kin.routes[0].corridors[0]
    placed = kin.obstacle_positions.copy()
    placed[:, 0] = lane.entry_center + 4.0 * lane.direction
    obs = kin.set_state(obstacle_positions=placed)
    phy.set_state(obstacle_positions=placed)
    policy, rng = ScriptedPolicy(cfg), np.random.default_rng(1)
    for _ in range(300):
        actions = noisy_scripted_actions(policy, obs, rng, noise=0.03)
        obs, r_k, term_k, trunc_k, info_k = kin.step(actions)
        _, r_p, term_p, trunc_p, info_p = phy.step(actions)
        np.testing.assert_allclose(phy.positions, kin.positions, rtol=0, atol=1e-9)
        np.testing.assert_allclose(phy.velocities, kin.velocities, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(phy.obstacle_positions, kin.obstacle_positions)
        np.testing.assert_array_equal(phy.status, kin.status)
        np.testing.assert_array_equal(term_p, term_k)
        np.testing.assert_array_equal(trunc_p, trunc_k)
        np.testing.assert_allclose(r_p, r_k, rtol=0, atol=1e-9)
        for name, term in info_k["reward_terms"].items():
            np.testing.assert_allclose(info_p["reward_terms"][name], term, rtol=0, atol=1e-9)
        if not (kin.status == FLYING).any():
            break
    assert not (kin.status == FLYING).any()
    assert {OBSTACLE, ARRIVED} <= set(kin.status.ravel().tolist())


@pytest.mark.parametrize("radius", [0.0, 0.5, 3.0])
def test_mujoco_obstacle_contact_iff_centres_closer_than_d_safe_plus_radius(radius):
    rng = np.random.default_rng(int(radius * 10))
    be = obstacle_backend(1, ObstacleConfig(static=1, radius=radius))
    for _ in range(3):
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        centre = np.array([1.0, -2.0, 5.0])
        for gap, touching in [(D_SAFE + radius - 1e-6, True), (D_SAFE + radius + 1e-6, False)]:
            p, v = start(be, [centre + gap * direction])
            still = np.broadcast_to(centre, (be.substeps + 1, 1, 1, 3))
            path, _, contacts = be.advance(p, v, np.zeros((1, 1, 3)), np.ones((1, 1), bool),
                                           still)
            assert be.obstacle_contacts.shape == (be.substeps, 1, 1, 1)
            assert be.obstacle_contacts.all() == touching and not contacts.any()
            assert be.obstacle_hit_substeps()[0, 0] == (0 if touching else be.substeps)
            np.testing.assert_allclose(path, np.broadcast_to(p, path.shape), rtol=0, atol=1e-12)


def test_obstacle_contacts_follow_the_given_path_per_substep_and_push_nobody():
    """Two UAVs fly through a static and a mobile obstacle at constant velocity: the
    contacts are those of a loop over the substep points, the flight stays the free one, and
    MuJoCo has no constraint for any contact (nefc = 0), concentric ones included."""
    obstacles = ObstacleConfig(static=1, mobile=1, radius=0.3)
    be = obstacle_backend(2, obstacles, num_worlds=2)
    s = be.substeps
    t = np.linspace(0.0, 1.0, s + 1)[:, None, None, None]
    p = np.array([[[0.0, 0.0, 0.0], [0.0, 5.0, 0.0]], [[1.0, 1.0, 1.0], [9.0, 9.0, 9.0]]])
    v = np.array([[[1.4, 0.0, 0.0], [0.0, 0.0, 1.2]], [[0.0, 1.3, 0.0], [0.0, 0.0, 0.0]]])
    fixed = np.array([[[0.8, 0.1, 0.0]], [[1.0, 1.9, 1.2]]])            # (B, 1, 3) static
    mobile = np.array([[[0.0, 5.0, 2.0]], [[9.0, 9.0, 7.0]]]) + t * np.array([0, 0, -2.0])
    obstacle_path = np.concatenate([np.broadcast_to(fixed, (s + 1, 2, 1, 3)), mobile], axis=2)
    be.reset_worlds(np.arange(2), p, v)
    path, v1, contacts = be.advance(p, v, np.zeros_like(p), np.ones((2, 2), bool), obstacle_path)
    np.testing.assert_allclose(path, p + v * t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(v1, v, rtol=0, atol=1e-12)
    gaps = np.linalg.norm(path[:-1, :, :, None] - obstacle_path[:-1, :, None], axis=-1)
    expected = gaps < D_SAFE + obstacles.radius
    assert expected[:, 0, 0, 0].any() and expected[:, 0, 1, 1].any() and not expected.all()
    assert expected[:, 1, 0, 0].any() and not expected[:, 1, 1].any()
    np.testing.assert_array_equal(be.obstacle_contacts, expected)
    first = expected.any(axis=-1)
    np.testing.assert_array_equal(be.obstacle_hit_substeps(),
                                  np.where(first.any(axis=0), first.argmax(axis=0), s))
    model = be.model
    data = mujoco.MjData(model)
    for offset in (0.0, 0.1, 0.45, 0.69):
        mujoco.mj_resetData(model, data)
        data.qpos[:3] = [offset, 0.0, 0.0]
        data.mocap_pos[:] = 0.0
        mujoco.mj_step(model, data)
        assert data.ncon >= 1 and data.nefc == 0, (offset, data.ncon, data.nefc)
        np.testing.assert_allclose(data.qvel, 0.0, atol=1e-12)


def _lane_at_exit(uavs=1):
    """Physics mode on one 20-long lane; uav_0 1.0 before the exit disc at full speed."""
    cfg = EnvConfig(obstacles=ObstacleConfig(static=1))
    batch = mjc.CorridorBatch(1, uavs, "c", mode="physics", config=cfg, seed=0, test=True)
    batch.reset()
    axis = batch.packed_routes.rotation[0, 0, 2]
    exit_ = batch.packed_routes.exit_center[0, 0]
    batch.set_state(positions=(exit_ - 1.0 * axis)[None, None],
                    velocities=(1.5 * axis)[None, None])
    return batch, exit_, axis


def test_uav_driven_into_a_static_obstacle_ends_with_obstacle_on_the_right_substep():
    """uav_0 flies 1.5 per step, 0.075 per substep, and crosses the exit disc 1.0 ahead on
    substep 13. An obstacle 0.2 before the exit is within d_safe after 0.4 (substep 5 of the
    swept test; MuJoCo sees the contact at the start of substep 6): the UAV ends with
    OBSTACLE, before it could arrive. One 0.6 beyond the exit would be hit on substep 16:
    the UAV arrives first."""
    batch, exit_, axis = _lane_at_exit()
    assert batch._backend.substeps == 20
    batch.set_state(obstacle_positions=(exit_ - 0.2 * axis)[None, None])
    _, rewards, terminated, _, info = batch.step(np.zeros((1, 1, 3)))
    assert batch.status[0, 0] == OBSTACLE and terminated[0, 0]
    assert info["reward_terms"]["obstacle"][0, 0] == mjc.Rewards().obstacle
    assert info["reward_terms"]["arrival"][0, 0] == 0
    assert batch._backend.obstacle_hit_substeps()[0, 0] == 6
    assert np.flatnonzero(batch._backend.obstacle_contacts[:, 0, 0, 0])[0] == 6

    batch, exit_, axis = _lane_at_exit()
    batch.set_state(obstacle_positions=(exit_ + 0.6 * axis)[None, None])
    batch.step(np.zeros((1, 1, 3)))
    assert batch.status[0, 0] == ARRIVED
    assert batch._backend.obstacle_hit_substeps()[0, 0] == 17   # after arriving: no hit


def test_contacts_alone_end_a_uav_on_their_substep():
    """The obstacle_hit that batch.step takes from MuJoCo (no swept test): detect ends the
    UAV with OBSTACLE on the contact's substep, before a breach later in the step."""
    be = obstacle_backend(1, ObstacleConfig(static=1))
    routes = PackedRoutes(1, 1)
    route = mjc.make_route("c", rng=np.random.default_rng(0), test=True)
    routes.set_route(WORLD, route)
    lane = route.corridors[0]
    centre = lane.centerline(np.array([0.5]))[0]
    side = lane.rotation[0]                              # across the lane
    p, v = start(be, [centre + 1.2 * side], [1.5 * side])  # out through the wall (r = 2)
    obstacle = np.broadcast_to(centre + 1.7 * side, (be.substeps + 1, 1, 1, 3))
    flying, index = np.ones((1, 1), bool), np.zeros((1, 1), np.int64)
    path, _, contacts = be.advance(p, v, np.zeros((1, 1, 3)), flying, obstacle)
    hit = be.obstacle_hit_substeps()
    # 0.5 away, closing 0.075 per substep: within d_safe at path[2]; outside the wall from
    # path[11] on (the breach is substep 10)
    assert hit[0, 0] == 2
    events = detect(path, index, flying, routes, D_SAFE, contacts, obstacle_hit=hit)
    assert events.obstacle[0, 0] and not events.breached[0, 0]
    late = np.full((1, 1), be.substeps - 1)
    assert detect(path, index, flying, routes, D_SAFE, contacts, obstacle_hit=late).breached[0, 0]


def test_parked_uavs_stay_far_below_every_obstacle():
    preset = scenario("htransrl-l21")
    batch = mjc.CorridorBatch(8, 4, mode="physics", scenario="htransrl-l21", seed=3,
                              auto_reset=True)
    batch.reset()
    rng = np.random.default_rng(0)
    for _ in range(10):
        batch.step(rng.uniform(size=(8, 4, 3)))
        assert batch.obstacle_positions[..., 2].min() > -0.01 * PARK_DEPTH
        assert not batch._backend.obstacle_contacts[:, batch.status != FLYING].any()
    assert preset.config.obstacles.margin < 0.01 * PARK_DEPTH
    be = batch._backend
    low = np.zeros((be.substeps + 1, 8, 7, 3))
    low[..., 2] = -PARK_DEPTH
    with pytest.raises(ValueError, match="parked UAVs"):
        be.advance(batch.positions, batch.velocities, np.zeros((8, 4, 3)),
                   np.ones((8, 4), bool), low)
    with pytest.raises(ValueError, match="obstacle_path must have shape"):
        be.advance(batch.positions, batch.velocities, np.zeros((8, 4, 3)),
                   np.ones((8, 4), bool))


def test_model_without_obstacles_is_unchanged_and_with_them_has_mocap_pairs_and_sensors():
    cfg = EnvConfig()
    plain = uav_model(5, cfg.physics, cfg.limits)
    assert plain.nmocap == 0 and plain.npair == 0 and plain.nsensor == 10
    m = uav_model(5, cfg.physics, cfg.limits, 7, 0.0)
    assert m.nmocap == 7 and m.npair == 35 and m.nsensor == 10 + 35
    assert m.nu == plain.nu and m.nq == plain.nq
    obstacle_geoms = [m.geom(mjc.names.obstacle(j)).id for j in range(7)]
    assert not m.geom_contype[obstacle_geoms].any() and not m.geom_conaffinity[obstacle_geoms].any()


# ---------------------------------------------------------------- MuJoCo instability

STIFF_DRAG = 1e8
"""A fluid density at which the drag of a UAV that moves makes MuJoCo diverge within the
first env step (while UAVs at rest in still air feel none)."""


@pytest.fixture
def mujoco_log_in_tmp(tmp_path, monkeypatch):
    """MuJoCo appends its warnings to MUJOCO_LOG.TXT in the working directory: not the
    checkout's."""
    monkeypatch.chdir(tmp_path)


@pytest.mark.parametrize("physics", [
    PhysicsConfig(drag=STIFF_DRAG), PhysicsConfig(drag=STIFF_DRAG, integrator="Euler"),
    dataclasses.replace(PhysicsConfig.ideal(), drag=STIFF_DRAG),
    dataclasses.replace(PhysicsConfig.quadrotor(), drag=STIFF_DRAG),
    dataclasses.replace(PhysicsConfig.quadrotor(), drag=STIFF_DRAG, lag=0.0)],
    ids=["rk4", "euler", "ideal", "quadrotor", "quadrotor-no-lag"])
def test_an_unstable_world_is_refused_by_name_and_nothing_moves(physics, mujoco_log_in_tmp):
    """MuJoCo resets a world it finds unstable (its UAVs jump to their parking spots, which
    the swept checks would read as breaches): the step is refused instead, naming the world,
    and the batch and the MuJoCo state stay as they were, so the other worlds fly on."""
    batch = mjc.CorridorBatch(3, 2, "c", mode="physics", seed=0,
                              config=EnvConfig(physics=physics))
    batch.reset()
    still = np.zeros((3, 2, 3))                  # no thrust: a0 = 0
    push = still.copy()
    push[1, 0] = [1.0, 0.5, 0.5]                   # world 1, uav_0 at full thrust
    be = batch._backend
    before = (batch.positions.copy(), batch.velocities.copy(), batch.status.copy(),
              be.qpos, be.qvel, be.quaternions)
    thrusts = be.rotor_thrusts if be.quadrotor else None
    with pytest.raises(ValueError, match=r"^MuJoCo's simulation of world 1 became unstable "
                                         r"by substep \d+ of \d+") as err:
        batch.step(push)
    assert "\n" not in str(err.value)
    after = (batch.positions, batch.velocities, batch.status, be.qpos, be.qvel, be.quaternions)
    for old, new in zip(before, after, strict=True):
        np.testing.assert_array_equal(new, old)
    if thrusts is not None:
        np.testing.assert_array_equal(be.rotor_thrusts, thrusts)
    batch.step(still)
    assert (batch.status == FLYING).all()


@pytest.mark.parametrize("physics", [PhysicsConfig(), PhysicsConfig.ideal()],
                         ids=["20-substeps", "one-substep"])
def test_a_world_with_a_non_finite_state_is_refused_by_name(physics, mujoco_log_in_tmp):
    """A NaN in the MuJoCo state: MuJoCo resets the world in its first substep, to a finite
    state; with one substep per env step its clock is all that tells."""
    be = backend(2, physics, num_worlds=3)
    p = np.array([[[0.0, 0.0, 12.0], [0.0, 1.0, 12.0]]] * 3)
    p[2, 1, 0] = np.nan
    be.reset_worlds(np.arange(3), p, np.zeros_like(p))
    qpos = be.qpos
    with pytest.raises(ValueError, match=f"world 2 became unstable by substep 1 of "
                                         f"{physics.substeps} "):
        be.advance(p, np.zeros_like(p), np.zeros_like(p), np.ones((3, 2), bool))
    np.testing.assert_array_equal(be.qpos, qpos)


@pytest.mark.parametrize("config, message", [
    (EnvConfig(limits=mjc.Limits(a_max=2e10)), r"PhysicsConfig.mass \* Limits.a_max = 2e\+10"),
    (EnvConfig(physics=dataclasses.replace(PhysicsConfig.quadrotor(), max_thrust=2e10)),
     r"PhysicsConfig.max_thrust = 2e\+10")])
def test_forces_beyond_mujocos_largest_control_are_refused(config, message):
    """MuJoCo zeroes a control beyond mjMAXVAL and stops the world's rollout."""
    with pytest.raises(ValueError, match=message) as err:
        PhysicsBackend(1, 2, config)
    assert "\n" not in str(err.value)


def test_a_refused_step_leaves_the_obstacles_and_the_rng_as_they_were(mujoco_log_in_tmp):
    """The obstacles move (and draw waypoints) before MuJoCo steps the UAVs: when MuJoCo's
    step is refused, their positions, waypoints, speeds and the batch's RNG are put back."""
    config = EnvConfig(physics=PhysicsConfig(drag=STIFF_DRAG),
                       obstacles=ObstacleConfig(static=1, mobile=2, jitter=0.1))
    batch = mjc.CorridorBatch(3, 2, "c", mode="physics", seed=0, config=config)
    batch.reset()
    push = np.zeros((3, 2, 3))
    push[1, 0] = [1.0, 0.5, 0.5]
    obstacles = {name: getattr(batch._obstacles, name).copy() for name in OBSTACLE_ARRAYS}
    rng = batch.rng.bit_generator.state
    with pytest.raises(ValueError, match="became unstable"):
        batch.step(push)
    for name, value in obstacles.items():
        np.testing.assert_array_equal(getattr(batch._obstacles, name), value, err_msg=name)
    assert batch.rng.bit_generator.state == rng


# ------------------------------------------- the air-relative drag (docs/weather.md)

BODY_DRAG = 0.4
"""N per m/s on the paper's unit mass: a drag time constant of 2.5 s."""
TURBULENT = WeatherConfig(intensity="severe", gust_rate=0.2, gust_amplitude=3.0,
                              gust_length=12.0, seed=3, units="si")


def drag_backend(num_uavs=2, num_worlds=1, wind=(0.0, 0.0, 0.0), weather=None,
                 limits=None, **physics):
    p = dataclasses.replace(PhysicsConfig(), wind=wind, **{"body_drag": BODY_DRAG, **physics})
    cfg = EnvConfig(physics=p, weather=weather or WeatherConfig(),
                    limits=limits or mjc.Limits())
    return PhysicsBackend(num_worlds, num_uavs, cfg)


def test_the_drag_force_is_minus_k_times_the_air_relative_velocity():
    """MuJoCo's force on each UAV (mj_forward: its joint's damping and the applied
    physics.air_force) is -body_drag (v - v_air), component by component (a plain loop),
    and turns nobody; a config without drag has the model of before (no damping)."""
    be = drag_backend(3)
    m = be.model
    assert m.nu == backend(3).model.nu == 3 * 3 and not backend(3).model.dof_damping.any()
    data = mujoco.MjData(m)
    rng = np.random.default_rng(4)
    v, air = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
    data.qvel[:] = rng.normal(size=m.nv)
    for i in range(3):
        data.qvel[6 * i:6 * i + 3] = v[i]
        data.qfrc_applied[6 * i:6 * i + 3] = air_force(be.physics, air[i])
    mujoco.mj_forward(m, data)
    force = data.qfrc_damper + data.qfrc_applied
    for i in range(3):
        for c in range(3):
            assert force[6 * i + c] == pytest.approx(-BODY_DRAG * (v[i, c] - air[i, c]),
                                                     rel=1e-12, abs=1e-15)
        np.testing.assert_array_equal(force[6 * i + 3:6 * i + 6], 0.0)


def test_in_still_air_a_gliding_uav_slows_down_exponentially():
    """No command, v0 below v_max: m dv/dt = -k v, so v = v0 e^(-k t / m) and the UAV
    glides v0 m / k (1 - e^(-k t / m)); to RK4's error, (k h / m)^5 / 120 per substep."""
    be = drag_backend(1)
    p0, v0 = start(be, [[0.0, 0.0, 12.0]], [[0.9, -0.5, 0.3]])
    p, v, mass, dt = p0, v0, be.physics.mass, be.limits.dt
    for step in range(1, 6):
        path, v, _ = be.advance(p, v, np.zeros((1, 1, 3)), np.ones((1, 1), bool))
        p = path[-1]
        decay = math.exp(-BODY_DRAG * step * dt / mass)
        np.testing.assert_allclose(v, v0 * decay, rtol=1e-8)
        np.testing.assert_allclose(p, p0 + v0 * mass / BODY_DRAG * (1 - decay), rtol=1e-8)
    assert np.abs(v).max() < 0.15 * np.abs(v0).max()


def test_a_constant_wind_carries_a_uav_at_rest_up_to_its_own_velocity():
    """Without a command the UAV's velocity relative to the air decays to zero:
    v = w (1 - e^(-k t / m)); ended (parked) UAVs wait in still air, at rest."""
    wind = np.array([0.6, -0.4, 0.1])
    be = drag_backend(2, wind=tuple(wind))
    p, v = start(be, [[0.0, 0.0, 12.0], [5.0, 0.0, 12.0]])
    flying = np.array([[True, False]])
    for step in range(1, 31):
        path, v, _ = be.advance(p, v, np.zeros((1, 2, 3)), flying)
        p = path[-1]
        np.testing.assert_allclose(v[0, 0], wind * (1 - math.exp(-BODY_DRAG * step)),
                                   rtol=1e-8)
    np.testing.assert_allclose(v[0, 0], wind, rtol=1e-5)
    np.testing.assert_allclose(be.qvel[0, 6:9], 0.0, atol=1e-15)


def test_turbulence_enters_the_drag_as_the_air_of_each_substep():
    """The air of substep s is the wind plus the weather, linear between its values at the
    step's ends (taken at the substep's middle); MuJoCo's trajectory is the exact solution
    of m dv/dt = -k (v - a_s) over each substep (a plain loop over worlds and substeps).
    v_max is raised above the air's speeds: no command, so no speed limit acts."""
    be = drag_backend(1, num_worlds=3, wind=(1.5, 0.5, 0.0), weather=TURBULENT,
                      limits=mjc.Limits(v_max=100.0))
    p = np.array([[[0.0, 0.0, 12.0]]] * 3)
    v = np.array([[[0.2, 0.0, -0.1]]] * 3)
    be.reset_worlds(np.arange(3), p, v)
    np.testing.assert_array_equal(be.weather.episodes, [1, 1, 1])
    s, h, mass = be.substeps, be.physics.timestep, be.physics.mass
    decay = math.exp(-BODY_DRAG * h / mass)
    for _ in range(8):
        before = be.weather.velocity.copy()
        path, new_v, _ = be.advance(p, v, np.zeros_like(p), np.ones((3, 1), bool))
        after = be.weather.velocity
        for b in range(3):
            x, u = p[b, 0].copy(), v[b, 0].copy()
            for k in range(s):
                a = np.array(be.physics.wind) + before[b] + (k + 0.5) / s * (after[b] - before[b])
                x = x + a * h + (u - a) * mass / BODY_DRAG * (1 - decay)
                u = a + (u - a) * decay
                np.testing.assert_allclose(path[k + 1, b, 0], x, rtol=1e-8, atol=1e-8)
            np.testing.assert_allclose(new_v[b, 0], u, rtol=1e-8, atol=1e-8)
        p, v = path[-1], new_v
    assert not np.allclose(v[0], v[1])                        # each world its own air


def test_turbulent_physics_is_the_same_on_every_run_and_thread_count():
    runs = []
    for threads in (1, 2, 1):
        be = drag_backend(3, num_worlds=4, wind=(2.0, 0.0, 0.0), weather=TURBULENT,
                          threads=threads)
        rng = np.random.default_rng(8)
        p = rng.uniform(-1.0, 1.0, (4, 3, 3)) + [0.0, 0.0, 12.0]
        v = np.zeros_like(p)
        be.reset_worlds(np.arange(4), p, v)
        flying = rng.random((4, 3)) < 0.8
        out = []
        for _ in range(6):
            path, v, _ = be.advance(p, v, rng.uniform(-0.3, 0.3, p.shape), flying)
            p = path[-1]
            out.append((path, v, be.qpos, be.qvel, be.weather.velocity.copy()))
        runs.append(out)
    for other in runs[1:]:
        for got, want in zip(other, runs[0], strict=True):
            for g, w in zip(got, want, strict=True):
                np.testing.assert_array_equal(g, w)


@pytest.mark.parametrize("physics, message", [
    (PhysicsConfig(), "needs PhysicsConfig.body_drag \\(or rotor_drag\\) > 0"),
    (PhysicsConfig(body_drag=0.1, drag=0.05), "feels the constant wind only")])
def test_weather_without_air_relative_drag_is_refused_in_one_line(physics, message):
    with pytest.raises(ValueError, match=message) as caught:
        PhysicsBackend(1, 2, EnvConfig(physics=physics, weather=TURBULENT))
    assert "\n" not in str(caught.value)


@pytest.mark.parametrize("kwargs, message", [
    ({"body_drag": -0.1}, "^PhysicsConfig.body_drag must be a non-negative number"),
    ({"rotor_drag": float("nan")}, "^PhysicsConfig.rotor_drag must be a non-negative number"),
    ({"rotor_drag": 0.1}, "^PhysicsConfig.rotor_drag: a point body has no rotors")])
def test_bad_drag_coefficients_are_one_line_errors(kwargs, message):
    with pytest.raises(ValueError, match=message) as caught:
        PhysicsConfig(**kwargs)
    assert "\n" not in str(caught.value)


def test_a_refused_step_takes_back_the_weathers_step(mujoco_log_in_tmp):
    be = drag_backend(2, num_worlds=2, weather=TURBULENT, body_drag=1e9)
    p = np.array([[[0.0, 0.0, 12.0], [2.0, 0.0, 12.0]]] * 2)
    be.reset_worlds(np.arange(2), p, np.zeros_like(p))
    saved = be.weather.state_dict()
    with pytest.raises(ValueError, match="became unstable"):
        be.advance(p, np.zeros_like(p), np.ones_like(p), np.ones((2, 2), bool))
    for key, value in be.weather.state_dict().items():
        np.testing.assert_equal(value, saved[key], err_msg=key)
