"""Physics mode with quadrotors: the airframe model, the flight controller (hover, step
response, tilt and thrust limits, mixer), the rotor actuators, the PettingZoo API,
determinism and bad configurations."""

import dataclasses
import math
import warnings

import mujoco
import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import mjcorridor as mjc
from mjcorridor import kernels, names
from mjcorridor.batch import FLYING
from mjcorridor.config import CRAZYFLIE_DRAG, GRAVITY, EnvConfig, PhysicsConfig, WeatherConfig
from mjcorridor.control import (
    CF2_INERTIA,
    CF2_MASS,
    Airframe,
    FlightController,
    quat_to_matrix,
    tilt,
)
from mjcorridor.physics import PhysicsBackend, airframe, check_timing, rotor_name, uav_model
from mjcorridor.policies import ScriptedPolicy
from tests.reference import assert_same_episodes

QUAD = PhysicsConfig.quadrotor()
CONFIG = EnvConfig(physics=QUAD)
LIMITS = CONFIG.limits
STEP_ERROR, SETTLING = 1e-3, 2.0
"""Step response: after SETTLING seconds (two env steps) of a constant command the
acceleration stays within STEP_ERROR m/s^2 (0.3% of a_max) of it on every substep."""


def backend(num_worlds, num_uavs, physics=QUAD):
    return PhysicsBackend(num_worlds, num_uavs, EnvConfig(physics=physics))


def start(be, positions, velocities=None):
    p = np.asarray(positions, dtype=float)
    v = np.zeros_like(p) if velocities is None else np.asarray(velocities, dtype=float)
    be.reset_worlds(np.arange(p.shape[0]), p, v)
    return p, v


def substeps(be):
    """Velocities (B, S, N, 3), quaternions (B, S, N, 4) and rotor thrusts (B, S, N, 4)
    at the end of each substep of the last advance."""
    traj = be._trajectory
    b, s, _ = traj.shape
    n = be._pos_cols.shape[0]
    rotors = traj[:, :, be._uav_cols[:, -4:]].reshape(b, s, n, 4)
    return traj[:, :, be._vel_cols], traj[:, :, be._quat_cols], rotors


# ------------------------------------------------------------------ configuration


def test_presets_keep_the_point_body_and_the_quadrotor_preset_is_a_crazyflie():
    assert PhysicsConfig().body == "point"
    assert PhysicsConfig() == PhysicsConfig(timestep=0.05, substeps=20, integrator="RK4",
                                            mass=1.0, lag=0.0)
    assert PhysicsConfig.ideal() == PhysicsConfig(timestep=1.0, substeps=1)
    assert PhysicsConfig.realistic() == PhysicsConfig(lag=0.1, drag=0.05)
    assert PhysicsConfig(body="quadrotor") == QUAD
    assert QUAD.mass == CF2_MASS == 0.027
    assert 4 * QUAD.max_thrust / (QUAD.mass * GRAVITY) == pytest.approx(2.25)
    assert QUAD.timestep * QUAD.substeps == pytest.approx(LIMITS.dt)
    check_timing(QUAD, LIMITS)
    frame = airframe(QUAD)
    assert frame.thrust_to_weight == pytest.approx(2.25)
    span = 2 * frame.arm + 2 * 0.0231
    assert 0.1 <= span <= 0.15                         # about 10 cm across


@pytest.mark.parametrize("kwargs, message", [
    ({"body": "hexacopter"}, "PhysicsConfig.body must be one of"),
    ({"body": "quadrotor", "max_thrust": 0.0}, "PhysicsConfig.max_thrust must be a positive"),
    ({"body": "quadrotor", "max_thrust": -0.1}, "PhysicsConfig.max_thrust must be a positive"),
    ({"body": "quadrotor", "max_thrust": 0.06}, "thrust-to-weight ratio .* is below 1"),
    ({"body": "quadrotor", "mass": 1.0}, "thrust-to-weight ratio .* is below 1"),
    ({"body": "quadrotor", "max_tilt": 90}, "PhysicsConfig.max_tilt must be in"),
])
def test_bad_quadrotor_configurations_are_one_line_errors(kwargs, message):
    with pytest.raises(ValueError, match=message) as err:
        PhysicsConfig(**kwargs)
    assert "\n" not in str(err.value)


def test_substeps_too_long_for_the_controller_are_refused():
    slow = dataclasses.replace(QUAD, timestep=0.1, substeps=10, lag=0.05)
    with pytest.raises(ValueError, match="too long for the quadrotor's flight controller") as err:
        PhysicsBackend(1, 1, EnvConfig(physics=slow))
    assert "\n" not in str(err.value)
    euler = dataclasses.replace(QUAD, integrator="Euler")     # 0.04: Euler needs 0.01
    with pytest.raises(ValueError, match="at most 0.01 with Euler"):
        check_timing(euler, LIMITS)
    check_timing(dataclasses.replace(euler, timestep=0.01, substeps=100), LIMITS)


def test_model_has_four_rotor_actuators_per_uav_under_real_gravity():
    m = uav_model(3, QUAD, LIMITS)
    frame = airframe(QUAD)
    assert m.nu == 12 and m.na == 12                        # four motor filters per UAV
    np.testing.assert_allclose(m.opt.gravity, [0.0, 0.0, -GRAVITY])
    np.testing.assert_allclose(m.body_gravcomp[1:], 0.0)
    np.testing.assert_allclose(m.body_mass[1:], CF2_MASS)
    np.testing.assert_allclose(m.body_inertia[1:], np.tile(CF2_INERTIA, (3, 1)))
    np.testing.assert_allclose(m.actuator_ctrlrange, np.tile([0.0, frame.max_thrust], (12, 1)))
    np.testing.assert_allclose(m.actuator_dynprm[:, 0], QUAD.lag)
    assert (m.actuator_trntype == mujoco.mjtTrn.mjTRN_SITE).all()
    for i in range(3):
        assert m.geom(names.uav(i)).size[0] == pytest.approx(LIMITS.d_safe / 2)
        for k in range(4):
            site = m.site(rotor_name(i, k))
            assert np.hypot(*site.pos[:2]) == pytest.approx(frame.arm)
            gear = m.actuator(rotor_name(i, k)).gear
            np.testing.assert_allclose(gear[:5], [0, 0, 1, 0, 0])
            assert abs(gear[5]) == pytest.approx(frame.torque_coefficient)


# ------------------------------------------------------------------ rotor actuators


def test_rotor_thrust_acts_along_the_body_z_axis():
    """Level: hover thrust holds; tilted, the same thrusts accelerate it sideways along the
    tilted body z (minus gravity); rotor drag torques cancel when the thrusts are equal and
    turn the body about z when they are not."""
    m = uav_model(1, QUAD, LIMITS)
    d = mujoco.MjData(m)
    frame = airframe(QUAD)
    d.act[:] = frame.hover_thrust
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.qacc, 0.0, atol=1e-12)
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = np.array([1.0, *rng.normal(0.0, 0.3, 3)])
        q /= np.linalg.norm(q)
        d.qpos[3:7] = q
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        body_z = quat_to_matrix(q)[:, 2]
        np.testing.assert_allclose(d.qacc[:3], GRAVITY * body_z - [0.0, 0.0, GRAVITY],
                                   atol=1e-12)
        np.testing.assert_allclose(d.qacc[3:], 0.0, atol=1e-9)
        assert np.hypot(*d.qacc[:2]) > 0.1
    d.qpos[3:7] = (1.0, 0.0, 0.0, 0.0)
    d.act[:] = frame.hover_thrust * np.array([1.1, 0.9, 1.1, 0.9])   # spin up 0 and 2
    mujoco.mj_forward(m, d)
    wrench = frame.allocation() @ d.act
    np.testing.assert_allclose(d.qacc[3:], wrench[1:] / np.array(CF2_INERTIA), rtol=1e-9)
    assert d.qacc[5] > 0 and abs(d.qacc[3]) < 1e-9 and abs(d.qacc[4]) < 1e-9


# ------------------------------------------------------------------ hover, step, limits


def test_zero_command_hovers_within_a_millimetre_for_100_steps():
    be = backend(2, 3)
    p, v = start(be, [[[1.0, 2.0, 3.0], [4.0, -1.0, 12.0], [0.0, 0.0, 0.0]],
                      [[-3.0, 5.0, 7.0], [8.0, 8.0, 8.0], [2.0, 2.0, -4.0]]])
    p0 = p.copy()
    flying = np.ones((2, 3), bool)
    for _ in range(100):
        path, v, _ = be.advance(p, v, np.zeros((2, 3, 3)), flying)
        p = path[-1]
        assert np.abs(path - p0).max() < 1e-3
    assert np.abs(p - p0).max() < 1e-3 and np.abs(v).max() < 1e-3
    np.testing.assert_allclose(be.rotor_thrusts, airframe(QUAD).hover_thrust, rtol=1e-6)
    assert np.degrees(tilt(be.quaternions)).max() < 1e-6


@pytest.mark.parametrize("accel", [[0.3, 0.0, 0.0], [0.0, -0.2, 0.2], [0.1, 0.1, -0.25],
                                   [0.0, 0.0, 0.3], [0.17, 0.17, 0.17]])
def test_step_response_tracks_a_constant_command(accel):
    """From hover, a constant command (4 steps: below v_max) is tracked to STEP_ERROR after
    SETTLING seconds; the tilt stays below its limit and every rotor in [0, max_thrust]."""
    be = backend(1, 1)
    p, v = start(be, [[[0.0, 0.0, 10.0]]])
    a = np.array(accel, dtype=float).reshape(1, 1, 3)
    h, top = QUAD.timestep, airframe(QUAD).max_thrust
    velocities, tilts, rotors = [v[0, 0]], [], []
    for _ in range(4):
        path, v, _ = be.advance(p, v, a, np.ones((1, 1), bool))
        p = path[-1]
        vel, quat, thrust = substeps(be)
        velocities.extend(vel[0, :, 0])
        tilts.extend(tilt(quat[0, :, 0]))
        rotors.append(thrust)
    measured = np.diff(np.array(velocities), axis=0) / h              # per substep
    t = h * np.arange(1, len(measured) + 1)
    assert np.abs(measured[t > SETTLING + 1e-9] - a[0, 0]).max() < STEP_ERROR
    assert np.abs(measured[t <= 1.0] - a[0, 0]).max() > STEP_ERROR   # it did take time
    assert max(tilts) < math.radians(QUAD.max_tilt)
    rotors = np.concatenate(rotors)
    assert rotors.min() >= 0.0 and rotors.max() <= top
    np.testing.assert_allclose(v[0, 0], 4 * a[0, 0], atol=0.02)      # kinematic: 4 a


@pytest.mark.parametrize("max_tilt", [0.5, 1.0])
def test_tilt_limit_binds_and_is_never_exceeded(max_tilt):
    """0.3 sideways needs atan(0.3 / g) = 1.75 degrees; below that the tilt saturates at
    the limit and the acceleration at g tan(limit)."""
    physics = dataclasses.replace(QUAD, max_tilt=max_tilt)
    be = backend(2, 4, physics)
    rng = np.random.default_rng(0)
    spots = np.zeros((2, 4, 3))
    spots[..., 0], spots[..., 2] = 3.0 * np.arange(4), 5.0
    p, v = start(be, spots)
    worst = 0.0
    for _ in range(8):
        a = np.zeros((2, 4, 3))
        a[..., :2] = rng.uniform(-0.3, 0.3, (2, 4, 2))
        a[0, 0] = (0.3, 0.0, 0.0)
        path, v, _ = be.advance(p, v, a, np.ones((2, 4), bool))
        p = path[-1]
        _, quat, thrust = substeps(be)
        worst = max(worst, tilt(quat).max())
        assert thrust.min() >= 0 and thrust.max() <= physics.max_thrust
    assert math.radians(max_tilt) * 0.99 < worst <= math.radians(max_tilt)


def test_speed_limit_is_folded_into_the_command():
    be = backend(1, 1)
    p, v = start(be, [[[0.0, 0.0, 0.0]]])
    speeds = []
    for _ in range(12):
        path, v, _ = be.advance(p, v, np.array([[[0.3, 0.0, 0.0]]]), np.ones((1, 1), bool))
        p = path[-1]
        speeds.append(np.linalg.norm(v))
    assert speeds[-1] == pytest.approx(LIMITS.v_max, abs=2e-3)
    assert max(speeds) < LIMITS.v_max * 1.01


# ------------------------------------------------------------------ controller and mixer


def controller(**kwargs):
    return FlightController(Airframe.crazyflie(**kwargs))


def test_mixer_round_trip_when_unsaturated():
    ctl = controller()
    frame = ctl.airframe
    rng = np.random.default_rng(0)
    thrust = rng.uniform(0.5, 1.5, 200) * 4 * frame.hover_thrust
    torque = rng.uniform(-1, 1, (200, 3)) * [2e-4, 2e-4, 2e-4]
    rotors = ctl.mix(thrust, torque)
    assert rotors.shape == (200, 4)
    assert rotors.min() > 0 and rotors.max() < frame.max_thrust      # really unsaturated
    wrench = rotors @ frame.allocation().T
    np.testing.assert_allclose(wrench[:, 0], thrust, rtol=1e-12)
    np.testing.assert_allclose(wrench[:, 1:], torque, rtol=1e-9, atol=1e-15)


def test_mixer_saturation_keeps_thrust_then_roll_pitch_then_yaw():
    ctl = controller()
    frame = ctl.airframe
    top, allocation = frame.max_thrust, frame.allocation()
    rng = np.random.default_rng(1)
    thrust = rng.uniform(0.2, 3.8, 300) * top
    torque = rng.normal(0.0, 1.0, (300, 3)) * [5e-3, 5e-3, 5e-3]     # far beyond range
    rotors = ctl.mix(thrust, torque)
    assert rotors.min() >= 0.0 and rotors.max() <= top
    wrench = rotors @ allocation.T
    np.testing.assert_allclose(wrench[:, 0], thrust, rtol=1e-12)       # thrust priority
    rp, want = wrench[:, 1:3], torque[:, :2]
    cross = rp[:, 0] * want[:, 1] - rp[:, 1] * want[:, 0]
    np.testing.assert_allclose(cross, 0.0, atol=1e-15)                 # direction kept
    assert ((rp * want).sum(axis=1) >= 0).all()
    scale = np.linalg.norm(rp, axis=1) / np.linalg.norm(want, axis=1)
    assert (scale <= 1 + 1e-12).all() and (scale < 0.99).any()
    # yaw: same sign, never more than asked, and cut only where a rotor is at a bound
    at_bound = ((rotors <= 1e-12) | (rotors >= top - 1e-12)).any(axis=1)
    yaw = wrench[:, 3]
    assert (yaw * torque[:, 2] >= -1e-18).all()
    assert (np.abs(yaw) <= np.abs(torque[:, 2]) * (1 + 1e-12)).all()
    assert at_bound[np.abs(yaw) < np.abs(torque[:, 2]) * (1 - 1e-9)].all()
    # without yaw, roll/pitch is cut only as far as the first rotor to reach a bound
    flat = torque * [1.0, 1.0, 0.0]
    rotors = ctl.mix(thrust, flat)
    cut = np.linalg.norm((rotors @ allocation.T)[:, 1:3], axis=1) < np.linalg.norm(
        flat[:, :2], axis=1) * (1 - 1e-9)
    assert cut.any()
    assert ((rotors <= 1e-12) | (rotors >= top - 1e-12))[cut].any(axis=1).all()
    # beyond full thrust every rotor is at its limit; no thrust, every rotor off
    np.testing.assert_allclose(ctl.mix(np.array([5 * top]), torque[:1]), top)
    np.testing.assert_allclose(ctl.mix(np.array([-1.0]), torque[:1]), 0.0)


def test_thrust_vector_respects_tilt_and_thrust_limits():
    ctl = controller(max_tilt=math.radians(20.0))
    frame = ctl.airframe
    rng = np.random.default_rng(2)
    accel = rng.normal(0.0, 30.0, (500, 3))                          # wild demands
    f = ctl.thrust_vector(accel)
    angle = np.arccos(f[:, 2] / np.linalg.norm(f, axis=1))
    assert angle.max() <= math.radians(20.0) + 1e-12
    assert angle.max() > math.radians(19.9)
    assert (f[:, 2] > 0).all()
    assert np.linalg.norm(f, axis=1).max() <= 4 * frame.max_thrust
    gentle = rng.uniform(-0.3, 0.3, (50, 3))                         # what the policy asks
    np.testing.assert_allclose(ctl.thrust_vector(gentle),
                               frame.mass * (gentle + [0.0, 0.0, GRAVITY]), rtol=1e-12)
    attitude = ctl.attitude(f)
    np.testing.assert_allclose(attitude @ np.swapaxes(attitude, 1, 2), np.tile(np.eye(3),
                               (500, 1, 1)), atol=1e-12)
    np.testing.assert_allclose(attitude[:, :, 2], f / np.linalg.norm(f, axis=1)[:, None],
                               atol=1e-12)
    assert (attitude[:, 0, 1] == 0).all()     # heading along x: b2 = b3 x e_x has no x part


def test_controller_is_vectorised_over_any_leading_axes():
    ctl = controller()
    rng = np.random.default_rng(3)
    shape = (3, 4)
    q = np.concatenate([np.ones(shape + (1,)), rng.normal(0, 0.05, shape + (3,))], axis=-1)
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    args = [rng.normal(size=shape + (3,)), rng.normal(size=shape + (3,)), q,
            rng.normal(size=shape + (3,)), rng.uniform(-0.3, 0.3, shape + (3,)),
            rng.normal(size=shape + (3,)), rng.normal(size=shape + (3,))]
    out = ctl(*args)
    assert out.shape == shape + (4,)
    for i, j in [(0, 0), (2, 3)]:
        np.testing.assert_allclose(ctl(*[x[i, j] for x in args]), out[i, j], rtol=1e-13)


# ------------------------------------------------------------------ whole episodes


def test_parallel_api_test_with_quadrotors():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(mjc.parallel_env(route="cttc", num_uavs=4, seed=0, mode="physics",
                                           config=CONFIG), num_cycles=100)


def test_quadrotor_episodes_are_deterministic_across_batches_and_resets():
    def episode(batch):
        obs, _ = batch.reset(seed=11)
        rng, record = np.random.default_rng(4), []
        policy = ScriptedPolicy(CONFIG)
        while (batch.status == FLYING).any():
            actions = np.clip(policy.act(obs) + rng.normal(0.0, 0.1, obs["self"].shape[:-1]
                                                            + (3,)), 0.0, 1.0)
            obs, rewards, term, trunc, info = batch.step(actions)
            record.append((obs, rewards, term, trunc, info["status"], batch.positions.copy(),
                           batch._backend.quaternions))
        return record

    first = mjc.CorridorBatch(2, 4, "ctc", mode="physics", config=CONFIG)
    a, b = episode(first), episode(first)
    c = episode(mjc.CorridorBatch(2, 4, "ctc", mode="physics",
                                  config=EnvConfig(physics=dataclasses.replace(QUAD,
                                                                               threads=1))))
    assert len(a) == len(b) == len(c) > 10
    assert_same_episodes(a, b, c)


def test_scripted_policy_flies_quadrotors_as_it_flies_points():
    kin = mjc.evaluate(ScriptedPolicy(), "cttc", 5, 4, seed=0, num_worlds=4)
    quad = mjc.evaluate(ScriptedPolicy(), "cttc", 5, 4, mode="physics", seed=0, num_worlds=4,
                        config=CONFIG)
    assert quad.arrival_rate == kin.arrival_rate == 1.0
    assert abs(quad.mean_travel_time - kin.mean_travel_time) < 2.0


@pytest.mark.slow
def test_long_random_episodes_stay_finite_and_within_limits():
    batch = mjc.CorridorBatch(4, 6, "cttc", mode="physics", seed=3, auto_reset=True,
                              config=CONFIG)
    batch.reset()
    rng = np.random.default_rng(0)
    top, limit = airframe(QUAD).max_thrust, math.radians(QUAD.max_tilt)
    for _ in range(300):
        batch.step(rng.uniform(size=(4, 6, 3)))
        be = batch._backend
        _, quat, thrust = substeps(be)
        assert tilt(quat).max() <= limit
        assert thrust.min() >= 0.0 and thrust.max() <= top
    be = batch._backend
    assert np.isfinite(be.qpos).all() and np.isfinite(be.qvel).all()
    assert np.isfinite(batch.positions).all() and np.isfinite(batch.velocities).all()


# ------------------------------------------------------------------ attitudes


def test_batch_attitudes_are_the_quadrotors_tilted_towards_their_acceleration():
    """CorridorBatch.attitudes: read-only (B, N, 4) unit quaternions, the MuJoCo state's;
    accelerating along the first lane (world x) tilts body z towards +x by
    atan(a / g) (level again once a UAV has ended); point bodies and kinematic mode: level."""
    level = np.tile([1.0, 0.0, 0.0, 0.0], (2, 3, 1))
    for mode, config in (("kinematic", CONFIG), ("physics", EnvConfig())):
        batch = mjc.CorridorBatch(2, 3, "cttc", mode=mode, seed=0, test=True, config=config)
        batch.reset(seed=0)
        batch.step(np.tile([1.0, 0.0, 0.5], (2, 3, 1)))
        np.testing.assert_allclose(batch.attitudes, level, atol=1e-12)
    batch = mjc.CorridorBatch(2, 3, "cttc", mode="physics", seed=0, test=True, config=CONFIG)
    batch.reset(seed=0)
    np.testing.assert_array_equal(batch.attitudes, level)
    for _ in range(2):
        batch.step(np.tile([1.0, 0.0, 0.5], (2, 3, 1)))      # full thrust along the lane
    q = batch.attitudes
    assert q.shape == (2, 3, 4) and not q.flags.writeable
    np.testing.assert_array_equal(q, batch._backend.quaternions)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-12)
    body_z = quat_to_matrix(q)[..., 2]
    assert (batch.status == FLYING).all()
    np.testing.assert_allclose(np.arctan2(body_z[..., 0], body_z[..., 2]),
                               math.atan2(LIMITS.a_max, GRAVITY), rtol=0.02)
    np.testing.assert_allclose(body_z[..., 1], 0.0, atol=1e-6)


def test_recording_holds_the_attitudes_of_every_step():
    from mjcorridor.render import rollout

    batch = mjc.CorridorBatch(1, 3, "cttc", mode="physics", seed=2, test=True, config=CONFIG)
    recording = rollout(batch, ScriptedPolicy(CONFIG), seed=2, max_steps=12)
    assert recording.attitudes.shape == (13, 3, 4)
    np.testing.assert_array_equal(recording.attitudes[0], np.tile([1.0, 0, 0, 0], (3, 1)))
    np.testing.assert_array_equal(recording.attitudes[-1], batch.attitudes[0])
    assert np.degrees(tilt(recording.attitudes[1:])).max() > 0.5      # they tilt to fly
    kinematic = rollout(mjc.CorridorBatch(1, 3, "cttc", seed=2, test=True),
                        ScriptedPolicy(), seed=2, max_steps=3)
    np.testing.assert_array_equal(kinematic.attitudes, np.tile([1.0, 0, 0, 0], (4, 3, 1)))


# ------------------------------------------------------------------ scenes


def test_scene_draws_quadrotors_with_arms_and_rotors():
    from mjcorridor.routes import make_route
    from mjcorridor.scene import build
    from mjcorridor.scene.mjcf import quadrotor_scale

    route = make_route("ct", rng=np.random.default_rng(0), test=True)
    m = build(route, 3, CONFIG).compile()
    d = mujoco.MjData(m)
    scale = quadrotor_scale(CONFIG)
    assert scale == pytest.approx(LIMITS.d_safe / (2 * (airframe(QUAD).arm + 0.0231)))
    for i in range(3):
        core = m.geom(names.uav(i))                         # the one a renderer recolours
        assert core.type == mujoco.mjtGeom.mjGEOM_BOX and core.bodyid == m.body(names.uav(i)).id
        parts = [m.geom(f"{names.uav(i)}_{p}_{k}") for p in ("arm", "rotor") for k in range(4)]
        assert all(p.bodyid == core.bodyid and p.contype == p.conaffinity == 0 for p in parts)
    # a tilted body tilts its rotors: the attitude is the free joint's quaternion
    adr = m.joint(names.uav(0)).qposadr[0]
    d.qpos[adr + 3:adr + 7] = (math.cos(0.2), math.sin(0.2), 0.0, 0.0)
    mujoco.mj_forward(m, d)
    rotors = np.array([d.geom_xpos[m.geom(f"{names.uav(0)}_rotor_{k}").id] for k in range(4)])
    heights = rotors[:, 2] - d.xpos[m.body(names.uav(0)).id][2]
    assert np.ptp(heights) > 0.1 * LIMITS.d_safe
    plain = build(route, 3).compile()
    assert plain.geom(names.uav(0)).type == mujoco.mjtGeom.mjGEOM_SPHERE


# ------------------------------------------------------------------ training


def test_tiny_quadrotor_training_run_from_the_shipped_policy_writes_a_checkpoint(tmp_path):
    """train.transrl --mode physics --physics quadrotor --init-policy transrl-4.pt: the run
    flies quadrotors from the shipped weights (a learning rate of 1e-9 leaves them as they
    were) and its checkpoint says so."""
    from pathlib import Path

    import torch

    from mjcorridor.training.options import Args
    from mjcorridor.training.transrl import main
    from mjcorridor.transrl import load_checkpoint, load_policy

    shipped = Path(__file__).resolve().parents[1] / "assets" / "policies" / "transrl-4.pt"
    args = Args(corridors=1, mode="physics", physics="quadrotor", init_policy=str(shipped),
                num_worlds=2, num_uavs=2, rollout_steps=8, epochs=1, minibatch_size=64,
                total_steps=2 * 8, lr=1e-9, d_model=16, heads=1, out=str(tmp_path / "run"),
                checkpoint_every=0, validate_every=0, progress=False, tensorboard=False)
    result = main(args)
    ckpt = load_checkpoint(result["checkpoint"])
    assert ckpt["kind"] == "training" and ckpt["counters"]["global_step"] == 16
    assert ckpt["args"]["physics"] == "quadrotor" and ckpt["args"]["mode"] == "physics"
    assert ckpt["env_config"]["physics"]["body"] == "quadrotor"
    start = load_checkpoint(shipped)
    shape = {k: ckpt["model_config"][k] for k in start["model_config"]}
    assert shape == start["model_config"]                     # its shape, not --d-model 16
    for name, tensor in start["model"].items():
        assert torch.allclose(ckpt["model"][name], tensor, atol=1e-6), name
    policy = load_policy(result["checkpoint"])
    assert policy.env_config.physics == PhysicsConfig.quadrotor()
    for bad, message in ((dict(mode="kinematic"), "--physics quadrotor needs --mode physics"),
                         (dict(physics="hexa"), "--physics must be one of"),
                         (dict(resume=result["checkpoint"]), "exclude each other")):
        with pytest.raises(ValueError, match=message) as err:
            main(dataclasses.replace(args, **bad))
        assert "\n" not in str(err.value)


# ------------------------------------------------------------------ compiled flight (numba)

needs_numba = pytest.mark.skipif(not kernels.AVAILABLE, reason="numba is not installed")


def random_controller_inputs(rng, count):
    """States from hover to wild (tilted up to upside down, fast spins, commands far beyond
    the thrust and tilt limits), as FlightController.__call__ takes them."""
    quat = rng.normal(size=(count, 4))
    quat[: count // 2, 0] += 4.0                   # half of them near level
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    scale = rng.choice([0.1, 1.0, 10.0], size=(count, 1))
    return [scale * rng.normal(size=(count, 3)), scale * rng.normal(size=(count, 3)), quat,
            scale * rng.normal(size=(count, 3)), scale * rng.normal(size=(count, 3)),
            scale * rng.normal(size=(count, 3)), scale * rng.normal(size=(count, 3))]


@needs_numba
@pytest.mark.parametrize("max_tilt", [30.0, 10.0])
def test_compiled_controller_gives_the_numpy_controllers_bits(max_tilt):
    """flight.rotor_thrusts does FlightController's arithmetic operation for operation: the
    same bits on every branch (tilt cap, lift limits, mixer saturation, rotors at 0 and at
    max_thrust)."""
    from mjcorridor import flight

    ctl = controller(max_tilt=math.radians(max_tilt))
    args = random_controller_inputs(np.random.default_rng(7), 4000)
    want = ctl(*args)
    got = flight.rotor_thrusts(flight.constants(ctl), *args)
    np.testing.assert_array_equal(got, want)
    top = ctl.airframe.max_thrust
    # the sample reaches every branch
    f = ctl.thrust_vector(args[4] + 4.0 * (args[6] - args[1]) + 4.0 * (args[5] - args[0]))
    assert (np.hypot(f[:, 0], f[:, 1]) >= f[:, 2] * math.tan(ctl.airframe.max_tilt)
            * (1 - 1e-12)).any()
    lift = 4 * top * np.array([0.1, 0.85])
    assert (f[:, 2] == lift[0]).any() and (f[:, 2] == lift[1]).any()
    assert (want == 0.0).any() and (want == top).any()
    assert ((want > 0.0) & (want < top)).all(axis=1).any()


def flown(backend_name, steps=12, threads=0, obstacles=0, **physics):
    """Every output of a quadrotor batch of 5 worlds of 4 UAVs on cttc (auto-reset, random
    actions) and the MuJoCo state, trajectories, sensors and rotor thrusts of each step."""
    config = EnvConfig(physics=dataclasses.replace(QUAD, threads=threads, **physics),
                       obstacles=mjc.ObstacleConfig(static=obstacles, mobile=obstacles),
                       backend=backend_name)
    batch = mjc.CorridorBatch(5, 4, "cttc", mode="physics", seed=3, auto_reset=True,
                              config=config)
    obs, _ = batch.reset()
    rng, record = np.random.default_rng(5), [(obs,)]
    be = batch._backend
    for _ in range(steps):
        obs, rewards, term, trunc, info = batch.step(rng.uniform(size=(5, 4, 3)))
        record.append((obs, rewards, term, trunc, info["status"], batch.positions.copy(),
                       be.qpos, be.qvel, be.rotor_thrusts.copy(), be._trajectory.copy(),
                       be._sensors.copy(), be.obstacle_contacts))
    return record


@needs_numba
@pytest.mark.parametrize("kwargs", [{}, {"obstacles": 2}, {"lag": 0.0}],
                         ids=["plain", "obstacles", "no-lag"])
def test_numba_backend_flies_quadrotors_bit_for_bit(kwargs):
    """The compiled flight (flight.fly_worlds on threads) gives the numpy path's bits: every
    observation, reward, status and position, the MuJoCo state, every substep's state and
    sensors, the rotor thrusts (the motor filters, or the last commands without lag)."""
    want, got = flown("numpy", **kwargs), flown("numba", **kwargs)
    assert_same_episodes(want, got)
    assert any(np.any(step[4] != FLYING) for step in want[1:])     # episodes end and restart


@needs_numba
def test_compiled_flight_is_the_same_on_any_thread_count():
    """One range of worlds per thread (5 worlds: uneven ranges), each world on its own
    MjData for the whole step: the thread count changes nothing."""
    runs = [flown("numba", steps=6, threads=threads) for threads in (1, 2, 3)]
    assert_same_episodes(*runs)


@needs_numba
@pytest.mark.parametrize("lag", [QUAD.lag, 0.0], ids=["lag", "no-lag"])
def test_an_unstable_quadrotor_is_refused_alike_by_both_backends(lag, tmp_path, monkeypatch):
    """The compiled flight runs every substep before it checks them: it names the same
    world and substep as the numpy path, which checks after each, and changes nothing."""
    monkeypatch.chdir(tmp_path)                  # MuJoCo writes MUJOCO_LOG.TXT here
    errors = []
    for name in ("numpy", "numba"):
        physics = dataclasses.replace(QUAD, drag=1.0e6, lag=lag)
        batch = mjc.CorridorBatch(3, 2, "c", mode="physics", seed=0,
                                  config=EnvConfig(physics=physics, backend=name))
        batch.reset()
        push = np.zeros((3, 2, 3))
        push[2, 1] = [1.0, 0.5, 0.5]
        be = batch._backend
        before = (batch.positions.copy(), be.qpos, be.qvel, be.rotor_thrusts.copy())
        with pytest.raises(ValueError, match="^MuJoCo's simulation of world 2 became") as err:
            batch.step(push)
        errors.append(str(err.value))
        after = (batch.positions, be.qpos, be.qvel, be.rotor_thrusts)
        for old, new in zip(before, after, strict=True):
            np.testing.assert_array_equal(new, old)
        batch.step(np.zeros((3, 2, 3)))
        assert (batch.status == FLYING).all()
    assert errors[0] == errors[1]


@needs_numba
def test_compiled_flight_without_mujocos_c_library_is_a_one_line_error(monkeypatch):
    from mjcorridor import flight

    monkeypatch.setattr(flight, "LIBRARY_PATTERNS", ("no-such-library*",))
    with pytest.raises(ValueError, match="needs MuJoCo's C library, not found in") as err:
        PhysicsBackend(2, 2, EnvConfig(physics=QUAD, backend="numba"))
    assert "\n" not in str(err.value)
    PhysicsBackend(2, 2, EnvConfig(physics=QUAD))         # the numpy path needs no library


# ------------------------------------------ body and rotor drag (docs/weather.md)

DRAGGED = dataclasses.replace(QUAD, **CRAZYFLIE_DRAG)
TURBULENT = WeatherConfig(intensity="severe", gust_rate=0.2, gust_amplitude=3.0,
                              gust_length=12.0, seed=3, units="si")


def test_body_and_rotor_drag_are_the_formula_at_any_attitude():
    """MuJoCo's force on a quadrotor with its rotors off (mj_forward) is the body drag
    -k_b (v - w) plus the rotor drag -k_r R diag(1, 1, 0) R^T (v - w), with no torque,
    against a plain loop, at random attitudes and body rates (the joints' damping and the
    applied physics.air_force of that state and air)."""
    from mjcorridor.physics import air_force

    n, be = 3, backend(1, 3, DRAGGED)
    m = be.model
    assert m.nu == 4 * n
    data = mujoco.MjData(m)
    rng = np.random.default_rng(2)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    v, air = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    for i in range(n):
        data.qpos[7 * i + 3:7 * i + 7] = q[i]
        data.qvel[6 * i:6 * i + 6] = np.concatenate([v[i], rng.normal(size=3)])
    data.act[:] = 0.0
    for i in range(n):
        data.qfrc_applied[6 * i:6 * i + 3] = air_force(DRAGGED, air[i], q[i], v[i])
    mujoco.mj_forward(m, data)
    force = data.qfrc_damper + data.qfrc_applied + data.qfrc_actuator
    kb, kr = DRAGGED.body_drag, DRAGGED.rotor_drag
    for i in range(n):
        r = quat_to_matrix(q[i])
        rel = v[i] - air[i]
        for c in range(3):
            plane = sum(r[c, j] * sum(r[k, j] * rel[k] for k in range(3)) for j in range(2))
            assert force[6 * i + c] == pytest.approx(-kb * rel[c] - kr * plane, rel=1e-9,
                                                     abs=1e-15)
        np.testing.assert_allclose(force[6 * i + 3:6 * i + 6], 0.0, atol=1e-15)


def test_a_hovering_quadrotor_drifts_with_a_constant_wind():
    """No command: the controller holds each step's start velocity, the drag pushes the
    quadrotor towards the wind's; it moves downwind ever faster, level within degrees, and
    climbs or sinks by a few per cent of its way downwind (the rotor drag of its rotor plane,
    tilted against the wind, has a vertical part)."""
    wind = (1.0, 0.0, 0.0)
    be = backend(1, 1, dataclasses.replace(DRAGGED, wind=wind))
    p, v = start(be, [[[0.0, 0.0, 12.0]]])
    speeds, tilts = [], []
    for _ in range(30):
        path, v, _ = be.advance(p, v, np.zeros((1, 1, 3)), np.ones((1, 1), bool))
        p = path[-1]
        speeds.append(v[0, 0, 0])
        tilts.append(tilt(be.quaternions[0, 0]))
    assert np.all(np.diff(speeds) > 0) and 0.0 < speeds[-1] < wind[0]
    assert abs(p[0, 0, 2] - 12.0) < 0.05 * p[0, 0, 0] and max(np.degrees(tilts)) < 5.0
    assert abs(p[0, 0, 1]) < 1e-3 * p[0, 0, 0]


def flown_in_weather(backend_name, threads=0, steps=8, lag=QUAD.lag):
    """Backend outputs of 4 worlds of 3 quadrotors in turbulence and wind (random commands,
    one UAV parked), the MuJoCo state, trajectories, sensors, thrusts and air of each step."""
    physics = dataclasses.replace(DRAGGED, threads=threads, wind=(2.0, -1.0, 0.0), lag=lag)
    be = PhysicsBackend(4, 3, EnvConfig(physics=physics, weather=TURBULENT,
                                        backend=backend_name))
    rng = np.random.default_rng(6)
    p = rng.uniform(-2.0, 2.0, (4, 3, 3)) + [0.0, 0.0, 12.0]
    v = np.zeros_like(p)
    be.reset_worlds(np.arange(4), p, v)
    flying = np.ones((4, 3), bool)
    flying[2, 1] = False
    record = []
    for _ in range(steps):
        path, v, contacts = be.advance(p, v, rng.uniform(-0.3, 0.3, p.shape), flying)
        p = path[-1]
        record.append((path, v, contacts, be.qpos, be.qvel, be.rotor_thrusts.copy(),
                       be._trajectory.copy(), be._sensors.copy(), be.weather.velocity.copy()))
    return record


@needs_numba
@pytest.mark.parametrize("lag", [QUAD.lag, 0.0], ids=["lag", "no-lag"])
def test_numba_backend_flies_quadrotors_in_weather_bit_for_bit(lag):
    """Body and rotor drag under turbulence and wind: the compiled flight applies the air's
    force with the numpy path's bits, on any thread count."""
    want = flown_in_weather("numpy", lag=lag)
    runs = [flown_in_weather("numba", threads=t, lag=lag) for t in (1, 2, 3)]
    for got in runs:
        for step_got, step_want in zip(got, want, strict=True):
            for g, w in zip(step_got, step_want, strict=True):
                np.testing.assert_array_equal(g, w)
    assert np.abs(want[-1][-1]).max() > 1.0                     # severe turbulence blew
