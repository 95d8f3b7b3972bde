"""Weather (mjcorridor/weather.py, docs/weather.md): Dryden turbulence after MIL-F-8785C low
altitude, exactly discretised; 1-cosine gusts; seeded per world and episode; the kinematic
disturbance; the SI delivery regime's presets."""

import math
from dataclasses import replace

import numpy as np
import pytest

from mjcorridor.batch import FLYING, CorridorBatch
from mjcorridor.config import (
    DELIVERY_SCALE,
    DELIVERY_SPEED_SCALE,
    EnvConfig,
    Limits,
    PhysicsConfig,
    WeatherConfig,
)
from mjcorridor.control import MAX_COLLECTIVE
from mjcorridor.kinematics import KinematicBackend
from mjcorridor.weather import (
    BLOCK,
    KNOT,
    STATES,
    DrydenFilter,
    WeatherKinematicBackend,
    WeatherState,
    dryden_psd,
    dryden_scales,
    gust_profile,
    sampled_dryden_psd,
    welch_psd,
)

FOOT = 0.3048


def series(config, steps, worlds=1, dt=1.0, wind=(0.0, 0.0, 0.0)):
    """(steps + 1, worlds, 3) air velocities of fresh worlds, from the reset on."""
    state = WeatherState(config, wind, dt, worlds)
    state.reset()
    return np.array([state.velocity.copy()] + [state.step().copy() for _ in range(steps)])


# ---------------------------------------------------------------- the Dryden model itself

def test_scale_lengths_and_intensities_follow_the_low_altitude_formulas():
    lengths, sigmas = dryden_scales(50 * FOOT, "moderate")
    base = 0.177 + 0.000823 * 50
    np.testing.assert_allclose(lengths / FOOT, [50 / base**1.2, 50 / base**1.2, 50])
    np.testing.assert_allclose(sigmas, np.array([1 / base**0.4, 1 / base**0.4, 1]) * 3 * KNOT)
    # at 1000 ft the low-altitude model is isotropic: L = h and one sigma for u, v and w
    lengths, sigmas = dryden_scales(1000 * FOOT, "severe")
    np.testing.assert_allclose(lengths, 1000 * FOOT, rtol=1e-12)
    np.testing.assert_allclose(sigmas, 4.5 * KNOT, rtol=1e-12)
    assert np.all(dryden_scales(12.0, "none")[1] == 0)
    light, severe = dryden_scales(12.0, "light")[1], dryden_scales(12.0, "severe")[1]
    np.testing.assert_allclose(severe, 3 * light)            # W20: 15 against 45 knots


@pytest.mark.parametrize("longitudinal", [True, False])
def test_the_one_sided_psd_integrates_to_sigma_squared(longitudinal):
    length, sigma, airspeed = 78.0, 1.4, 5.0
    t = np.linspace(0.0, math.pi / 2, 400001)[1:-1]     # omega = (V / L) tan t, all of [0, inf)
    omega = airspeed / length * np.tan(t)
    integrand = dryden_psd(omega, length, sigma, airspeed, longitudinal) * (
        airspeed / length / np.cos(t) ** 2)
    assert np.sum(integrand) * (t[1] - t[0]) == pytest.approx(sigma**2, rel=1e-4)


def expm(matrix):
    """A plain matrix exponential (scaling and squaring of a long Taylor series)."""
    squarings = max(0, int(math.ceil(math.log2(max(np.abs(matrix).sum(), 1e-300)))) + 4)
    small = matrix / 2**squarings
    result, term = np.eye(len(matrix)), np.eye(len(matrix))
    for k in range(1, 30):
        term = term @ small / k
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return result


def continuous_model(lengths, airspeed):
    """(A, b) of the filter states in physical time: dx = A x dt + b dW (unit Wiener W per
    component), the states of DrydenFilter (each lag's state scaled by sqrt(T / pi))."""
    a, b = np.zeros((STATES, STATES)), np.zeros((STATES, 3))
    for axis, rows in ((0, [0]), (1, [1, 2]), (2, [3, 4])):
        t = lengths[axis] / airspeed
        first = rows[0]
        a[first, first] = -1 / t
        if len(rows) == 2:
            a[first + 1, first], a[first + 1, first + 1] = 1 / t, -1 / t
        b[first, axis] = 1 / math.sqrt(t)
    return a, b


@pytest.mark.parametrize("dt", [1e-4, 0.02, 0.5, 1.0, 60.0])
def test_the_discretisation_is_the_exact_one(dt):
    """Transition = the matrix exponential of the continuous filters; noise = the integral of
    e^(A s) b b^T e^(A^T s) over the step (quadrature); the stationary covariance is kept by a
    step; and the outputs' variances are sigma^2 and their PSDs |C (j w - A)^-1 b|^2 / pi the
    Dryden ones."""
    lengths, sigmas = dryden_scales(30.0, "moderate")
    airspeed = 6.0
    f = DrydenFilter(lengths, sigmas, airspeed, dt)
    a, b = continuous_model(lengths, airspeed)
    np.testing.assert_allclose(f.transition, expm(a * dt), rtol=1e-10, atol=1e-14)
    points = 2001                                     # Simpson's rule over [0, dt]
    step, power, values = expm(a * dt / (points - 1)), np.eye(STATES), []
    for _ in range(points):
        values.append(power @ b @ b.T @ power.T)
        power = power @ step
    weights = np.ones(points)
    weights[1:-1:2], weights[2:-1:2] = 4, 2
    noise = np.tensordot(weights * dt / (3 * (points - 1)), np.array(values), axes=1)
    np.testing.assert_allclose(f.noise, noise, rtol=1e-6, atol=1e-12 * np.abs(noise).max())
    np.testing.assert_allclose(f.transition @ f.stationary @ f.transition.T + f.noise,
                               f.stationary, atol=1e-14)
    np.testing.assert_allclose(np.diag(f.output @ f.stationary @ f.output.T), sigmas**2)
    omega = np.geomspace(1e-3, 1e2, 50)
    for axis in range(3):
        gain = np.array([f.output[axis] @ np.linalg.solve(1j * w * np.eye(STATES) - a,
                                                          b[:, axis]) for w in omega])
        np.testing.assert_allclose(np.abs(gain) ** 2 / math.pi,
                                   dryden_psd(omega, lengths[axis], sigmas[axis], airspeed,
                                              axis == 0), rtol=1e-10)


def test_welch_gives_white_noise_its_flat_psd():
    """Sampled white noise of variance s^2 has the one-sided PSD s^2 dt / pi per rad/s over
    [0, pi / dt] (the estimator's normalisation)."""
    dt, s = 0.25, 1.7
    noise = s * np.random.default_rng(0).standard_normal((4096, 64))
    omega, psd = welch_psd(noise, dt, 256)
    assert omega[-1] == pytest.approx(math.pi / dt)
    np.testing.assert_allclose(psd[1:-1], s**2 * dt / math.pi, rtol=0.08)
    assert psd[1:-1].mean() == pytest.approx(s**2 * dt / math.pi, rel=0.01)


PSD_CASES = [(WeatherConfig(intensity="light", altitude=12.0, units="si"), (0.0, 0.0, 0.0),
              1.0),
             (WeatherConfig(intensity="severe", altitude=90.0, units="si"), (6.0, 8.0, 0.0),
              0.5)]
PSD_TOLERANCE = 0.08
"""Largest relative error allowed in a band of 8 frequency bins. The estimate averages 128
worlds x 15 segments: over seeds 0-7 of both cases a band's error has a standard deviation
of 1.2% (2.4% in the lowest band, bins 2-9, which also reads 1.2% high: the Hann window's
leakage where the spectrum is steepest); the largest of the 48 runs' band errors was 6.4%
(u, severe, lowest band), seed 0's is 5.4%."""


@pytest.mark.parametrize("config, wind, dt", PSD_CASES)
def test_the_sampled_series_has_the_dryden_psd(config, wind, dt):
    """Welch's PSD of u, v and w (in the axes along and across the mean wind) matches the
    Dryden PSD sampled every dt, bin bands from the third bin to the Nyquist frequency."""
    segment, worlds = 512, 128
    air = series(config, 8 * segment - 1, worlds, dt, wind)          # (4096, worlds, 3)
    state = WeatherState(config, wind, dt, 1)
    uvw = air @ state.axes.T                                         # world -> (u, v, w)
    lengths, sigmas = dryden_scales(config.altitude, config.intensity)
    for axis in range(3):
        omega, psd = welch_psd(uvw[:, :, axis], dt, segment)
        want = sampled_dryden_psd(omega, lengths[axis], sigmas[axis], state.airspeed,
                                  axis == 0, dt)
        bands = slice(2, 2 + 8 * ((len(omega) - 3) // 8))
        ratio = (psd[bands].reshape(-1, 8).mean(axis=1) / want[bands].reshape(-1, 8).mean(axis=1))
        assert np.abs(ratio - 1).max() < PSD_TOLERANCE, (axis, ratio.round(3))
        assert np.var(uvw[:, :, axis]) == pytest.approx(sigmas[axis] ** 2, rel=0.1)


def test_the_airspeed_is_the_mean_wind_with_a_floor_and_u_lies_along_it():
    light = WeatherConfig(intensity="light", units="si")
    state = WeatherState(light, (3.0, 4.0, 0.0), 1.0, 1)
    assert state.airspeed == 5.0
    assert WeatherState(replace(light, airspeed_floor=7.0), (3.0, 4.0, 0.0),
                        1.0, 1).airspeed == 7.0
    assert WeatherState(light, (0.0, 12.0, 0.0), 1.0, 1).airspeed == 12.0
    # a paper wind of 0.3 x 0.4 units: 3 x 4 m/s, under the floor
    paper = WeatherState(replace(light, units="paper"), (0.3, 0.4, 0.0), 1.0, 1)
    assert paper.airspeed == 5.0 and paper.step_seconds == 0.75
    np.testing.assert_allclose(paper.axes, state.axes, atol=1e-15)
    np.testing.assert_allclose(state.axes, [[0.6, 0.8, 0], [-0.8, 0.6, 0], [0, 0, 1]])
    np.testing.assert_allclose(state.axes @ state.axes.T, np.eye(3), atol=1e-15)
    assert np.linalg.det(state.axes) == pytest.approx(1.0)


# ----------------------------------------------------------------------------- gusts

def test_the_one_cosine_gust_rises_to_its_amplitude_at_d_m_and_falls_back():
    amplitude, length = 3.0, 20.0
    x = np.linspace(-5.0, 45.0, 5001)
    speed = gust_profile(x, amplitude, length)
    assert speed[x < 0].max() == 0 and speed[x > 2 * length].max() == 0
    assert gust_profile(length, amplitude, length) == pytest.approx(amplitude)
    assert gust_profile(length / 2, amplitude, length) == pytest.approx(amplitude / 2)
    rise = (x >= 0) & (x <= length)
    assert np.all(np.diff(speed[rise]) >= 0)
    np.testing.assert_allclose(gust_profile(2 * length - x[rise], amplitude, length),
                               speed[rise], atol=1e-12)              # symmetric about d_m
    assert gust_profile(1e-3, amplitude, length) < 1e-7              # smooth onset (x^2)


def test_gusts_blow_the_profile_along_their_direction_at_the_configured_rate():
    config = WeatherConfig(gust_rate=0.05, gust_amplitude=3.0, gust_length=20.0, units="si")
    worlds, steps, dt = 8, 10000, 0.5
    state = WeatherState(config, (0.0, 0.0, 0.0), dt, worlds)
    state.reset()
    air, onset, direction = [], [], []
    for _ in range(steps):
        air.append(state.step().copy())
        onset.append(state.gust_onset.copy())
        direction.append(state.gust_direction.copy())
    air, onset, direction = np.array(air), np.array(onset), np.array(direction)
    time = dt * np.arange(1, steps + 1)[:, None]
    x = np.where(np.isfinite(onset), state.airspeed * (time - onset), -1.0)
    want = gust_profile(x, 3.0, 20.0)[..., None] * direction
    np.testing.assert_allclose(air, want, atol=1e-12)
    assert np.abs(air).max() == pytest.approx(3.0, abs=0.05)
    blowing = np.isfinite(onset)
    np.testing.assert_allclose(np.linalg.norm(direction[blowing], axis=1), 1.0)
    # onsets only while no gust blows: a Poisson count over the gust-free time
    starts = [np.unique(onset[blowing[:, b], b]) for b in range(worlds)]
    count = sum(len(s) for s in starts)
    free = worlds * steps * dt - count * state.gust_duration
    expected = config.gust_rate * free
    assert abs(count - expected) < 5 * math.sqrt(expected), (count, expected)
    assert min(np.diff(s).min() for s in starts) >= state.gust_duration  # one at a time


# ------------------------------------------------------------------ seeds and draws

def reference_series(config, wind, dt, world, episode, steps):
    """A plain loop for one world: its generator, its draws in blocks, the filters and gusts
    updated component by component."""
    state = WeatherState(config, wind, dt, 1)       # for the matrices and constants only
    f = state.filter
    bits = np.random.PCG64(np.random.SeedSequence(config.seed, spawn_key=(world,)))
    rng = np.random.Generator(bits.advance(episode * 2**96))
    initial = rng.standard_normal(STATES)
    x = [sum(f.stationary_factor[i, j] * initial[j] for j in range(STATES))
         for i in range(STATES)]
    onset, direction, time, out = math.nan, [0.0, 0.0, 0.0], 0.0, []
    for k in range(steps + 1):
        if k:
            if (k - 1) % BLOCK == 0:
                normals = rng.standard_normal((BLOCK, 8))
                waits = rng.standard_exponential(BLOCK)
            n, wait = normals[(k - 1) % BLOCK, :STATES], waits[(k - 1) % BLOCK]
            turn = normals[(k - 1) % BLOCK, STATES:]
            x = [sum(f.transition[i, j] * x[j] + f.noise_factor[i, j] * n[j]
                     for j in range(STATES)) for i in range(STATES)]
            if config.gust_rate > 0:
                free = time if math.isnan(onset) else max(time, onset + state.gust_duration)
                if free + wait / config.gust_rate < time + dt:
                    onset = free + wait / config.gust_rate
                    norm = math.sqrt(sum(c * c for c in turn))
                    direction = [c / norm for c in turn]
            time += dt
        uvw = [sum(f.output[i, j] * x[j] for j in range(STATES)) for i in range(3)]
        air = [sum(uvw[i] * state.axes[i, c] for i in range(3)) for c in range(3)]
        if not math.isnan(onset):
            speed = float(gust_profile(state.airspeed * (time - onset), config.gust_amplitude,
                                       config.gust_length))
            air = [a + speed * d for a, d in zip(air, direction, strict=True)]
        out.append(air)
    return np.array(out)


GUSTY = WeatherConfig(intensity="moderate", gust_rate=0.2, gust_amplitude=4.0,
                      gust_length=15.0, seed=7, units="si")
"""An SI weather (its state's tests and the SI regime's)."""
PAPER_GUSTY = replace(GUSTY, units="paper")
"""The same inputs for the paper-unit EnvConfig()."""


def test_the_vectorised_worlds_match_a_plain_loop_per_world():
    air = series(GUSTY, 150, worlds=3, dt=0.5, wind=(2.0, -1.0, 0.0))
    for b in range(3):
        np.testing.assert_allclose(air[:, b], reference_series(GUSTY, (2.0, -1.0, 0.0), 0.5,
                                                               b, 0, 150), rtol=1e-12,
                                   atol=1e-12)


def test_a_worlds_draws_depend_only_on_the_seed_its_index_and_its_episode():
    wide, narrow = series(GUSTY, 200, worlds=7), series(GUSTY, 200, worlds=3)
    np.testing.assert_array_equal(wide[:, :3], narrow)               # bitwise, whatever B
    np.testing.assert_array_equal(series(GUSTY, 200, worlds=3), narrow)   # and run to run
    assert not np.array_equal(series(replace(GUSTY, seed=8), 200, worlds=3), narrow)
    assert not np.array_equal(narrow[:, 0], narrow[:, 1])
    state = WeatherState(GUSTY, (0.0, 0.0, 0.0), 1.0, 3)
    state.reset()
    kept = []
    for k in range(200):
        if k == 50:
            state.reset(np.array([1]))                               # world 1: episode 1
        kept.append(state.step().copy())
    kept = np.array(kept)
    np.testing.assert_array_equal(kept[:, [0, 2]], narrow[1:, [0, 2]])
    episode1 = reference_series(GUSTY, (0.0, 0.0, 0.0), 1.0, 1, 1, 150)
    np.testing.assert_allclose(kept[50:, 1], episode1[1:], rtol=1e-12, atol=1e-12)


def test_step_before_reset_is_refused():
    state = WeatherState(GUSTY, (0.0, 0.0, 0.0), 1.0, 2)
    with pytest.raises(RuntimeError, match="reset"):
        state.step()


# -------------------------------------------------------------------- paper units

def test_the_paper_field_is_the_si_field_of_the_scaled_env_over_the_speed_scale():
    """A paper-unit weather at dt = 1 under a wind w flies the SI weather of the same inputs
    at dt = 0.75 s under 10 w (DELIVERY_SCALE / DELIVERY_SPEED_SCALE, DELIVERY_SPEED_SCALE),
    divided by DELIVERY_SPEED_SCALE, sample for sample: the same filters, gust onsets and
    frozen distances, in seconds and m/s."""
    wind = (0.7, -0.4, 0.1)
    scaled = tuple(DELIVERY_SPEED_SCALE * w for w in wind)
    paper = WeatherState(PAPER_GUSTY, wind, 1.0, 3)
    si = WeatherState(GUSTY, scaled, 0.75, 3)
    assert paper.airspeed == si.airspeed == math.hypot(*scaled) > GUSTY.airspeed_floor
    np.testing.assert_array_equal(paper.axes, si.axes)
    paper.reset()
    si.reset()
    onsets = 0
    for _ in range(400):
        np.testing.assert_array_equal(paper.velocity, si.velocity / DELIVERY_SPEED_SCALE)
        np.testing.assert_array_equal(paper.gust_onset, si.gust_onset)
        paper.step()
        si.step()
        onsets += np.isfinite(si.gust_onset).sum()
    np.testing.assert_array_equal(paper.time, si.time)
    np.testing.assert_array_equal(paper.time, [400 * 0.75] * 3)
    assert onsets > 0


def test_light_turbulence_in_paper_units_is_a_tenth_of_its_si_sigma():
    """Light turbulence at 12 m has sigma_u = 1.44 m/s: 0.144 paper speed units (0.1 of
    v_max), not 1.44 (about v_max). Over 64 worlds x 3000 paper steps (2250 s each, 144
    time constants L_u / V)."""
    light = WeatherConfig(intensity="light")
    air = series(light, 3000, worlds=64)                             # paper dt = 1
    uvw = air @ WeatherState(light, (0.0, 0.0, 0.0), 1.0, 1).axes.T
    sigmas = dryden_scales(light.altitude, "light")[1]
    assert sigmas[0] == pytest.approx(1.44, abs=0.005)
    np.testing.assert_allclose(uvw.std(axis=(0, 1)), sigmas / DELIVERY_SPEED_SCALE, rtol=0.05)
    assert uvw[:, :, 0].std() < 0.1 * EnvConfig().limits.v_max * 1.05


# ---------------------------------------------------- the kinematic mode's disturbance

def test_calm_weather_leaves_the_kinematic_step_as_it_was():
    gustless = EnvConfig(weather=WeatherConfig(gust_rate=0.5, gust_amplitude=0.0))
    assert gustless.weather.calm
    for config in (EnvConfig(), gustless):
        batch = CorridorBatch(2, 4, "cttc", seed=3, config=config)
        assert type(batch._backend) is KinematicBackend
    windy = CorridorBatch(2, 4, "cttc", seed=3, config=EnvConfig(weather=PAPER_GUSTY))
    assert isinstance(windy._backend, WeatherKinematicBackend)


def test_the_air_carries_each_flying_uav_by_its_worlds_mean_air_velocity():
    """Step by step with the same actions, with and without weather, the calm batch set to
    the windy one's air-relative velocities (v - w_k): positions differ by
    (w_k + w_k+1) / 2 dt per world (UAV by UAV), and the windy velocities (over the ground)
    are the calm ones plus w_k+1. The SI regime and the scripted policy keep the UAVs
    flying."""
    from mjcorridor.policies import ScriptedGains, ScriptedPolicy

    si = EnvConfig.delivery()
    config = replace(si, weather=replace(GUSTY, altitude=90.0))
    policy = ScriptedPolicy(config, ScriptedGains(separation=0.9 * DELIVERY_SCALE))
    calm = CorridorBatch(3, 5, "cttc", seed=11, config=si)
    windy = CorridorBatch(3, 5, "cttc", seed=11, config=config)
    calm.reset()
    obs, _ = windy.reset()
    weather = windy._backend.weather
    moved = 0
    for _ in range(12):
        before = weather.velocity.copy()
        flying = windy.status == FLYING
        actions = policy.act(obs)
        calm.set_state(positions=windy.positions,
                       velocities=windy.velocities - before[:, None, :],
                       corridor_index=windy.corridor_index, status=windy.status)
        calm.step(actions)
        obs, *_ = windy.step(actions)
        after = weather.velocity
        for b in range(3):
            for i in range(5):
                if flying[b, i]:
                    drift = 0.5 * (before[b] + after[b]) * config.limits.dt
                    np.testing.assert_allclose(windy.positions[b, i],
                                               calm.positions[b, i] + drift, atol=1e-9)
                    np.testing.assert_allclose(windy.velocities[b, i],
                                               calm.velocities[b, i] + after[b], atol=1e-12)
                    moved += 1
    assert moved > 100


def test_each_reset_starts_the_worlds_next_weather_episode():
    batch = CorridorBatch(2, 3, "cttc", seed=0, config=EnvConfig(weather=PAPER_GUSTY))
    batch.reset()
    weather = batch._backend.weather
    first = weather.velocity.copy()
    np.testing.assert_array_equal(weather.episodes, [1, 1])
    batch.reset(worlds=np.array([1]))
    np.testing.assert_array_equal(weather.episodes, [1, 2])
    np.testing.assert_array_equal(weather.velocity[0], first[0])
    assert not np.array_equal(weather.velocity[1], first[1])


def test_a_batch_that_loads_a_state_dict_flies_on_with_the_same_weather():
    """The state dict holds the weather: a fresh batch that loads one flies the source's
    steps bit for bit; a state saved before it held the weather (no key) starts the
    worlds' weather afresh at the first step."""
    config = EnvConfig(weather=PAPER_GUSTY)
    source = CorridorBatch(2, 3, "cttc", seed=0, config=config)
    source.reset()
    for _ in range(3):
        source.step(np.full((2, 3, 3), 0.5))
    saved = source.state_dict()
    fresh = CorridorBatch(2, 3, "cttc", seed=1, config=config)
    fresh.load_state_dict(saved)
    for _ in range(10):
        source.step(np.full((2, 3, 3), 0.5))
        fresh.step(np.full((2, 3, 3), 0.5))
        np.testing.assert_array_equal(fresh.positions, source.positions)
    old = CorridorBatch(2, 3, "cttc", seed=0, config=config)
    old.load_state_dict({k: v for k, v in saved.items() if k != "weather"})
    old.step(np.full((2, 3, 3), 0.5))
    seconds = config.limits.dt * DELIVERY_SCALE / DELIVERY_SPEED_SCALE   # 0.75 s a step
    np.testing.assert_array_equal(old._backend.weather.time, [seconds] * 2)
    calm = CorridorBatch(2, 3, "cttc", seed=0)
    with pytest.raises(ValueError, match="^saved batch has a weather state, this batch a calm"):
        calm.load_state_dict(saved)


def test_a_seed_restarts_the_weather_as_a_new_batch_of_that_seed():
    """reset(seed=s) flies the weather of a new batch of seed s, twice alike."""
    config = EnvConfig(weather=PAPER_GUSTY)
    new = CorridorBatch(2, 3, "cttc", seed=4, config=config)
    new.reset()
    want = new._backend.weather.velocity.copy()
    other = CorridorBatch(2, 3, "cttc", seed=9, config=config)
    other.reset()
    assert not np.array_equal(other._backend.weather.velocity, want)
    for _ in range(2):
        other.reset(seed=4)
        np.testing.assert_array_equal(other._backend.weather.velocity, want)
        other.step(np.full((2, 3, 3), 0.5))


def test_a_physics_batch_flies_the_weather_through_the_drag():
    from mjcorridor.physics import PhysicsBackend

    for body in ("point", "quadrotor"):
        si = EnvConfig.delivery(body)
        config = replace(si, weather=replace(si.weather, intensity="light"))
        batch = CorridorBatch(2, 3, "cttc", mode="physics", seed=0, config=config)
        assert isinstance(batch._backend, PhysicsBackend) and batch._backend.weather is not None
        batch.reset()
        batch.step(np.full((2, 3, 3), 0.5))
        np.testing.assert_array_equal(batch._backend.weather.episodes, [1, 1])
    with pytest.raises(ValueError, match="needs PhysicsConfig.body_drag") as caught:
        CorridorBatch(1, 2, "cttc", mode="physics",
                      config=EnvConfig(weather=WeatherConfig(intensity="light")))
    assert "\n" not in str(caught.value)


def test_physics_mode_drags_the_uavs_by_the_paper_field_in_paper_units():
    """A paper-unit point body with body drag k: its weather is the SI field of the scaled
    env over DELIVERY_SPEED_SCALE, sample for sample (as in kinematic mode), and MuJoCo's
    trajectory is the exact solution of m dv/dt = -k (v - a_s) in the env's units, a_s the
    wind plus that field, linear over the step (a plain loop over the substeps)."""
    from mjcorridor.physics import PhysicsBackend

    drag, wind = 0.4, (0.3, 0.1, 0.0)
    physics = PhysicsConfig(body_drag=drag, wind=wind)
    be = PhysicsBackend(1, 1, EnvConfig(physics=physics, weather=PAPER_GUSTY,
                                        limits=Limits(v_max=100.0)))
    si = WeatherState(GUSTY, tuple(DELIVERY_SPEED_SCALE * w for w in wind), 0.75, 1)
    p, v = np.array([[[0.0, 0.0, 12.0]]]), np.array([[[0.2, 0.0, -0.1]]])
    be.reset_worlds(np.arange(1), p, v)
    si.reset()
    s, h, mass = be.substeps, be.physics.timestep, be.physics.mass
    decay = math.exp(-drag * h / mass)
    for _ in range(6):
        before = be.weather.velocity.copy()
        np.testing.assert_array_equal(before, si.velocity / DELIVERY_SPEED_SCALE)
        path, v1, _ = be.advance(p, v, np.zeros_like(p), np.ones((1, 1), bool))
        si.step()
        after = be.weather.velocity
        x, u = p[0, 0].copy(), v[0, 0].copy()
        for k in range(s):
            a = np.array(wind) + before[0] + (k + 0.5) / s * (after[0] - before[0])
            x = x + a * h + (u - a) * mass / drag * (1 - decay)
            u = a + (u - a) * decay
            np.testing.assert_allclose(path[k + 1, 0, 0], x, rtol=1e-8, atol=1e-8)
        np.testing.assert_allclose(v1[0, 0], u, rtol=1e-8, atol=1e-8)
        p, v = path[-1], v1


# ------------------------------------------------------------------- configuration

@pytest.mark.parametrize("name, value", [
    ("intensity", "strong"), ("intensity", None), ("altitude", 2.0), ("altitude", 400.0),
    ("altitude", float("nan")), ("airspeed_floor", 0.0), ("airspeed_floor", "5"),
    ("gust_rate", -0.1), ("gust_rate", float("inf")), ("gust_amplitude", -1.0),
    ("gust_length", 0.0), ("gust_length", True), ("seed", -1), ("seed", 1.5),
    ("seed", True), ("units", "SI"), ("units", None)])
def test_a_bad_weather_field_is_one_value_error_line_naming_it(name, value):
    with pytest.raises(ValueError, match=f"^WeatherConfig.{name} must be ") as caught:
        WeatherConfig(**{name: value})
    assert "\n" not in str(caught.value)


def test_the_env_config_refuses_a_weather_that_is_not_a_weather_config():
    with pytest.raises(ValueError, match="^EnvConfig.weather must be a WeatherConfig"):
        EnvConfig(weather="light")


@pytest.mark.parametrize("name, value", [("num_worlds", 0), ("num_worlds", True),
                                         ("dt", 0.0), ("dt", float("nan"))])
def test_a_bad_weather_state_argument_is_one_line(name, value):
    kwargs = {"config": GUSTY, "wind": (0.0, 0.0, 0.0), "dt": 1.0, "num_worlds": 2,
              name: value}
    with pytest.raises(ValueError, match=f"^WeatherState: {name} must be"):
        WeatherState(**kwargs)


def test_a_gust_shorter_than_two_steps_is_refused_in_one_line():
    short = WeatherConfig(gust_rate=0.1, gust_length=4.0, units="si")  # 8 m / 5 m/s = 1.6 s
    with pytest.raises(ValueError, match="^WeatherConfig.gust_length: a gust lasts 2 d_m / V"):
        WeatherState(short, (0.0, 0.0, 0.0), 1.0, 1)
    WeatherState(short, (0.0, 0.0, 0.0), 0.5, 1)                 # 3.2 steps: flown
    paper = replace(short, units="paper")                        # a paper step is 0.75 s
    WeatherState(paper, (0.0, 0.0, 0.0), 1.0, 1)
    with pytest.raises(ValueError, match="less than two steps of 0.825 s"):
        WeatherState(paper, (0.0, 0.0, 0.0), 1.1, 1)


def test_a_checkpoints_env_config_keeps_the_weather():
    from mjcorridor.transrl.checkpoint import env_config_from_dict, env_config_to_dict

    config = replace(EnvConfig.delivery(), weather=GUSTY)
    assert env_config_from_dict(env_config_to_dict(config)) == config
    older = env_config_to_dict(EnvConfig())
    del older["weather"]                                   # a file written before weather
    assert env_config_from_dict(older).weather == WeatherConfig()


# ------------------------------------------------------------------ the SI regime

def test_the_delivery_regime_scales_the_papers_lengths_to_its_limits():
    paper, si = EnvConfig(), EnvConfig.delivery()
    assert si.limits == Limits.delivery()
    assert (si.limits.v_max, si.limits.a_max) == (15.0, 4.0)
    assert si.limits.dt <= paper.limits.dt
    # lengths scale as the stopping distance v_max^2 / a_max
    stop = si.limits.v_max**2 / si.limits.a_max
    assert stop / (paper.limits.v_max**2 / paper.limits.a_max) == pytest.approx(DELIVERY_SCALE)
    for section, name in [("limits", "d_safe"), ("corridors", "radius"), ("spawn", "spacing"),
                          ("observation", "sensing_radius"), ("corridors", "altitude")]:
        assert getattr(getattr(si, section), name) == pytest.approx(
            DELIVERY_SCALE * getattr(getattr(paper, section), name))
    assert si.weather.altitude == si.corridors.altitude == 90.0
    assert si.weather.units == "si" and paper.weather.units == "paper"
    with pytest.raises(ValueError, match="^EnvConfig.delivery: the weather section must have "
                                         "units='si'") as caught:
        EnvConfig.delivery(weather=WeatherConfig(intensity="light"))
    assert "\n" not in str(caught.value)


def test_the_delivery_airframes_fit_the_regime():
    """The heavier quadrotor lifts itself, holds a_max at constant altitude within the
    controller's thrust and tilt limits (22 degrees, 1.08 weights of thrust), and its
    substeps pass the physics backend's timing check; the point body's substeps too."""
    from mjcorridor.physics import check_timing

    limits, quad = Limits.delivery(), PhysicsConfig.delivery()
    assert quad.body == "quadrotor" and quad.mass > 50 * PhysicsConfig.quadrotor().mass
    weight = quad.mass * 9.81
    assert 4 * quad.max_thrust / weight == pytest.approx(1.90, abs=0.01)
    tilt = math.degrees(math.atan2(limits.a_max, 9.81))
    assert 20 < tilt < quad.max_tilt
    assert quad.mass * math.hypot(9.81, limits.a_max) < MAX_COLLECTIVE * 4 * quad.max_thrust
    for physics in (quad, PhysicsConfig.delivery("point")):
        check_timing(physics, limits)


def test_the_compiled_backend_flies_the_weather_as_the_numpy_one():
    pytest.importorskip("numba")
    runs = []
    for backend in ("numpy", "numba"):
        batch = CorridorBatch(3, 6, "cttc", seed=5, config=EnvConfig(weather=PAPER_GUSTY),
                              backend=backend, auto_reset=True)
        batch.reset()
        rng = np.random.default_rng(1)
        runs.append([])
        for _ in range(20):
            batch.step(rng.random((3, 6, 3)))
            runs[-1].append((batch.positions.copy(), batch.status.copy()))
    for (p0, s0), (p1, s1) in zip(*runs, strict=True):
        np.testing.assert_array_equal(p0, p1)
        np.testing.assert_array_equal(s0, s1)


def test_the_delivery_quadrotors_tilt_far_beyond_the_papers_regime():
    """Iris-class quadrotors flown by the scripted policy in the SI regime tilt by more than
    10 degrees (the paper's a_max needs 1.75) and stay within the controller's limit."""
    from mjcorridor.policies import ScriptedGains, ScriptedPolicy

    config = EnvConfig.delivery("quadrotor")
    policy = ScriptedPolicy(config, ScriptedGains(separation=0.9 * DELIVERY_SCALE))
    batch = CorridorBatch(1, 3, "cttc", mode="physics", seed=0, config=config, test=True)
    obs, _ = batch.reset()
    tilts = []
    for _ in range(12):
        obs, *_ = batch.step(policy.act(obs))
        q = batch.attitudes[batch.status == FLYING]                      # (flying, 4) wxyz
        tilts.extend(np.degrees(np.arccos(1 - 2 * (q[:, 1] ** 2 + q[:, 2] ** 2))))
    assert np.all(batch.status == FLYING)
    assert 10 < max(tilts) <= config.physics.max_tilt + 1


def test_two_pettingzoo_envs_of_one_seed_fly_the_same_weather():
    from mjcorridor.env import parallel_env

    runs = []
    for _ in range(2):
        env = parallel_env(route="cttc", num_uavs=3, config=EnvConfig(weather=PAPER_GUSTY))
        obs, _ = env.reset(seed=4)
        runs.append([])
        for _ in range(8):
            if not env.agents:
                break
            obs, *_ = env.step({a: np.full(3, 0.5) for a in env.agents})
            runs[-1].append({a: o["self"].copy() for a, o in obs.items()})
            runs[-1][-1]["positions"] = env.batch.positions.copy()
    assert len(runs[0]) == len(runs[1]) > 0
    for first, second in zip(*runs, strict=True):
        assert first.keys() == second.keys()
        for agent in first:
            np.testing.assert_array_equal(first[agent], second[agent])


# ------------------------------------------------------------- the weather's own state

def stepped(state, steps):
    return np.array([state.step().copy() for _ in range(steps)])


@pytest.mark.parametrize("saved_at", [1, 37, BLOCK, BLOCK + 1])
def test_a_loaded_state_dict_flies_on_bit_for_bit(saved_at):
    """Saved mid-block, at a block's end and just after a refill, with a world reset in
    its second episode and one never reset: the loaded copy flies on with the source's
    bits (filters, gusts, blocks of draws, generators)."""
    source = WeatherState(GUSTY, (2.0, 1.0, 0.0), 0.5, 3)
    source.reset(np.array([0, 1]))
    stepped_worlds = WeatherState(GUSTY, (2.0, 1.0, 0.0), 0.5, 3)
    assert not stepped_worlds.started[2]
    source.reset(np.array([2]))
    stepped(source, 5)
    source.reset(np.array([1]))
    stepped(source, saved_at)
    saved = source.state_dict()
    copy = WeatherState(GUSTY, (2.0, 1.0, 0.0), 0.5, 3)
    copy.load_state_dict(saved)
    np.testing.assert_array_equal(copy.velocity, source.velocity)
    np.testing.assert_array_equal(stepped(copy, 150), stepped(source, 150))
    copy.reset(np.array([0]))
    source.reset(np.array([0]))
    np.testing.assert_array_equal(stepped(copy, 70), stepped(source, 70))
    assert copy.state_dict()["episodes"].tolist() == source.state_dict()["episodes"].tolist()


def test_a_state_dict_is_a_copy_and_keeps_never_reset_worlds_unstarted():
    state = WeatherState(GUSTY, (0.0, 0.0, 0.0), 1.0, 2)
    state.reset(np.array([0]))
    saved = state.state_dict()
    saved["state"][:] = 99.0
    assert not (state.state == 99.0).any()
    copy = WeatherState(GUSTY, (0.0, 0.0, 0.0), 1.0, 2)
    copy.load_state_dict(state.state_dict())
    np.testing.assert_array_equal(copy.started, [True, False])


@pytest.mark.parametrize("change, message", [
    (lambda s: s.pop("waits"), "misses the key 'waits'"),
    (lambda s: s.update(version=9), "version 9"),
    (lambda s: s.update(num_worlds=3), "num_worlds=3"),
    (lambda s: s.update(dt=0.25), "dt=0.25"),
    (lambda s: s["config"].update(intensity="light"), "config="),
    (lambda s: s["config"].update(units="paper"), "config="),
    (lambda s: s.update(state=s["state"][:1]), "state must be a float64 array of shape"),
    (lambda s: s.update(cursor=s["cursor"].astype(float)), "cursor must be a int64 array"),
    (lambda s: s["cursor"].__setitem__(0, BLOCK + 1), "cursor must lie in"),
    (lambda s: s.update(seeds=[None]), "seeds must be a list of 2"),
    (lambda s: s["seeds"].__setitem__(1, -2), "seed must be None or an integer"),
    (lambda s: s["generators"].__setitem__(0, None), "world 0: its generator, cursor"),
    (lambda s: s["generators"].__setitem__(1, {"state": 3}), "world 1: not a PCG64 state"),
])
def test_a_bad_weather_state_is_one_line_and_changes_nothing(change, message):
    state = WeatherState(GUSTY, (0.0, 0.0, 0.0), 1.0, 2)
    state.reset()
    stepped(state, 3)
    saved = state.state_dict()
    change(saved)
    target = WeatherState(GUSTY, (0.0, 0.0, 0.0), 1.0, 2)
    with pytest.raises(ValueError, match=message) as caught:
        target.load_state_dict(saved)
    assert "\n" not in str(caught.value)
    assert not target.started.any()
    with pytest.raises(ValueError, match="^a weather state is a dict"):
        target.load_state_dict([saved])
    with pytest.raises(ValueError, match="other turbulence axes"):
        WeatherState(GUSTY, (0.0, 3.0, 0.0), 1.0, 2).load_state_dict(state.state_dict())


def test_reseeding_starts_episode_zero_of_the_seeds_stream_world_by_world():
    """reseed(s) then reset flies what a new WeatherState of seed s flies; a reseeded world's
    current episode goes on until its reset; the other worlds keep their streams."""
    fresh = WeatherState(GUSTY, (0.0, 0.0, 0.0), 1.0, 3, seed=5)
    fresh.reset()
    want = np.concatenate([fresh.velocity[None], stepped(fresh, 80)])
    plain = series(GUSTY, 80, worlds=3)
    state = WeatherState(GUSTY, (0.0, 0.0, 0.0), 1.0, 3)
    state.reset()
    stepped(state, 10)
    state.reset()
    state.reseed(5)
    state.reset()
    got = np.concatenate([state.velocity[None], stepped(state, 80)])
    np.testing.assert_array_equal(got, want)
    assert not np.array_equal(want, plain)
    state.reseed(None, worlds=np.array([1]))
    going_on = stepped(state, 5)
    fresh_world = stepped(fresh, 5)
    np.testing.assert_array_equal(going_on, fresh_world)        # until world 1's reset
    state.reset(np.array([1]))
    np.testing.assert_array_equal(state.velocity[1], plain[0, 1])
    np.testing.assert_array_equal(state.episodes, [1, 1, 1])
    with pytest.raises(ValueError, match="^WeatherState: seed must be None or an integer"):
        state.reseed(-1)
    with pytest.raises(ValueError, match="^WeatherState: seed must be None or an integer"):
        WeatherState(GUSTY, (0.0, 0.0, 0.0), 1.0, 3, seed=1.5)


def test_an_undone_step_is_as_if_it_had_not_been_made():
    """undo_step (a physics step MuJoCo refused) at any point of a block, the refill's step
    among them: the next steps are the uninterrupted run's."""
    want = series(GUSTY, 140, worlds=2)[1:]
    state = WeatherState(GUSTY, (0.0, 0.0, 0.0), 1.0, 2)
    state.reset()
    got = []
    for k in range(140):
        if k in (0, 5, BLOCK, BLOCK + 1, 2 * BLOCK):
            state.step()
            state.undo_step()
        got.append(state.step().copy())
    np.testing.assert_array_equal(np.array(got), want)
    with pytest.raises(RuntimeError, match="no step to undo"):
        state.undo_step()
        state.undo_step()


def test_checking_a_state_writes_nothing_until_it_is_written():
    source = WeatherState(GUSTY, (0.0, 0.0, 0.0), 1.0, 2)
    source.reset()
    stepped(source, 9)
    target = WeatherState(GUSTY, (0.0, 0.0, 0.0), 1.0, 2)
    checked = target.checked_state(source.state_dict())
    assert not target.started.any()
    target.write_state(checked)
    np.testing.assert_array_equal(stepped(target, 80), stepped(source, 80))
