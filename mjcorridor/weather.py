"""Weather of the worlds: Dryden turbulence and discrete 1-cosine gusts (docs/weather.md).

Models after MIL-F-8785C (and MIL-HDBK-1797), low altitude, computed in m, s and m/s:

- Dryden turbulence: the components u (longitudinal: along the horizontal mean wind, world
  x without one), v (lateral, horizontal) and w (vertical, up) are white noise through the
  shaping filters H_u(s) = sigma_u sqrt(2 L_u / (pi V)) / (1 + T_u s) and H_v(s) = sigma_v
  sqrt(L_v / (pi V)) (1 + sqrt(3) T_v s) / (1 + T_v s)^2 (w alike), T = L / V. Each filter
  is discretised exactly (``DrydenFilter``): its sampled state is a Gauss-Markov chain whose
  transition is the filter's matrix exponential and whose noise covariance is the integral
  of the impulse response, so the samples have the Dryden statistics at any step length.
- Gusts: "1-cosine" pulses V_m / 2 (1 - cos(pi x / d_m)) over the frozen distance x in
  [0, 2 d_m] (rising to V_m at d_m, the specification's ramp, then its mirror image so that
  a gust ends), in a random direction, with onsets a Poisson process of ``gust_rate`` per
  second while no gust blows.

One field per world, the same at every UAV of the world: the scale lengths (L_w = h, L_u =
L_v of 80 to 260 m at 12 to 90 m above ground) exceed the distances between UAVs that can
interact (d_safe, the sensing radius), so neighbours meet the same air; independent streams
per UAV would decorrelate the air of UAVs a few metres apart and overstate the relative
disturbance that makes collisions. The field is frozen turbulence carried past the UAVs at
V = max(|mean wind|, airspeed_floor) (Taylor's hypothesis with the world's air moving, not
the UAVs: one field per world has one V). Without the floor, hovering UAVs in calm mean
wind would meet an air that never changes (T = L / V infinite); the floor stands for the
eddies' own decay and the UAVs' motion through the air.

Units: the config's inputs are SI. With WeatherConfig.units "si" the env's dt and wind are
read as s and m/s and the air velocity given back in m/s. With "paper" (the default) the env
is the SI delivery regime shrunk by DELIVERY_SCALE in length and DELIVERY_SPEED_SCALE in
speed: its step is dt DELIVERY_SCALE / DELIVERY_SPEED_SCALE seconds (0.75 s for the paper's
dt = 1) and its wind times DELIVERY_SPEED_SCALE m/s, the field is computed in SI from them
(the filters' discretisation, the gusts' onsets per second and the frozen field's V) and its
velocity divided by DELIVERY_SPEED_SCALE: the same samples as the "si" field of that scaled
config, over DELIVERY_SPEED_SCALE.

Draws: world b has its own generator, PCG64 of SeedSequence(WeatherConfig.seed,
spawn_key=(b,)) (SeedSequence((WeatherConfig.seed, seed), ...) once ``reseed`` gave it a
seed); its e-th episode (counted by ``reset`` since the stream was seeded) draws from that
stream advanced by e * EPISODE_SPAN (``PCG64.advance``: no episode comes near that many
draws, and restarting a stream is cheaper than seeding a new one), in blocks of BLOCK
steps. So the draws are bitwise the same whatever the number of worlds, the other worlds'
resets and threads, and the same air comes back in the same world and episode under any
policy (paired comparisons). ``state_dict`` holds all of it: a state that loads it flies on
bit for bit.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .config import DELIVERY_SCALE, DELIVERY_SPEED_SCALE, EnvConfig, WeatherConfig
from .geometry import FloatArray
from .kinematics import KinematicBackend

FOOT = 0.3048
"""m per international foot."""
KNOT = 1852.0 / 3600.0
"""m/s per knot."""
W20_KNOTS = {"none": 0.0, "light": 15.0, "moderate": 30.0, "severe": 45.0}
"""Wind speed at 20 ft (knots) of each intensity, MIL-F-8785C low altitude."""
BLOCK = 64
"""Steps of draws a world's generator makes at a time: (BLOCK, NORMALS) standard normals,
then BLOCK standard exponentials (the gusts' onsets)."""
NORMALS = 8
"""Normals per world and step: 5 driving the filters (u: 1, v: 2, w: 2), then 3 for the
direction of a gust."""
EPISODE_SPAN = 2**96
"""Draws between the starts of a world's episodes in its PCG64 stream (period 2^128)."""
STATES = 5
"""Filter states per world: u (1), v (2), w (2)."""
STATE_VERSION = 1
"""Version of ``WeatherState.state_dict``."""


def _check_seed(seed: object) -> None:
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int | np.integer)
                             or seed < 0):
        raise ValueError(f"WeatherState: seed must be None or an integer >= 0, got {seed!r}")


def dryden_scales(altitude: float, intensity: str) -> tuple[FloatArray, FloatArray]:
    """Scale lengths L (m) and intensities sigma (m/s) of (u, v, w) at `altitude` (m),
    MIL-F-8785C low altitude: L_w = h, L_u = L_v = h / (0.177 + 0.000823 h)^1.2, sigma_w =
    0.1 W20, sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4 (h in feet)."""
    h = altitude / FOOT
    base = 0.177 + 0.000823 * h
    lengths = np.array([h / base**1.2, h / base**1.2, h]) * FOOT
    sigma_w = 0.1 * W20_KNOTS[intensity] * KNOT
    return lengths, np.array([sigma_w / base**0.4, sigma_w / base**0.4, sigma_w])


def dryden_psd(omega: FloatArray, length: float, sigma: float, airspeed: float,
               longitudinal: bool) -> FloatArray:
    """One-sided PSD (m^2/s^2 per rad/s, integrating to sigma^2 over omega in [0, inf)) of the
    u component (longitudinal) or of v and w: sigma^2 (2 L / (pi V)) / (1 + (L omega / V)^2),
    or sigma^2 (L / (pi V)) (1 + 3 (L omega / V)^2) / (1 + (L omega / V)^2)^2."""
    x2 = (length * np.asarray(omega) / airspeed) ** 2
    scale = sigma**2 * length / (math.pi * airspeed)
    return 2 * scale / (1 + x2) if longitudinal else scale * (1 + 3 * x2) / (1 + x2) ** 2


def gust_profile(x: FloatArray, amplitude: float, length: float) -> FloatArray:
    """Gust speed at frozen distance x (m) from its onset: V_m / 2 (1 - cos(pi x / d_m)) for
    x in [0, 2 d_m] (V_m at d_m), 0 elsewhere."""
    x = np.asarray(x, dtype=float)
    inside = (x >= 0) & (x <= 2 * length)
    return np.where(inside, 0.5 * amplitude * (1 - np.cos(np.pi * x / length)), 0.0)


def welch_psd(x: FloatArray, dt: float, segment: int) -> tuple[FloatArray, FloatArray]:
    """Welch's one-sided PSD per rad/s of series x (time along axis 0, any columns after it,
    averaged): Hann windows of `segment` samples overlapping by half, no detrending (the
    turbulence has zero mean). Returns (omega (segment // 2 + 1,), psd)."""
    window = np.hanning(segment)[(slice(None),) + (None,) * (np.ndim(x) - 1)]
    spectra = [np.abs(np.fft.rfft(window * x[s:s + segment], axis=0)) ** 2
               for s in range(0, len(x) - segment + 1, segment // 2)]
    psd = np.mean(spectra, axis=0).reshape(segment // 2 + 1, -1).mean(axis=1)
    return (2 * math.pi * np.fft.rfftfreq(segment, dt),
            psd * dt / (math.pi * float(np.sum(window**2))))


def sampled_dryden_psd(omega: FloatArray, length: float, sigma: float, airspeed: float,
                       longitudinal: bool, dt: float, folds: int = 400) -> FloatArray:
    """The PSD of the Dryden process sampled every dt: ``dryden_psd`` folded (aliased) into
    [0, pi / dt], sum over k of PSD(|omega + 2 pi k / dt|), |k| <= folds."""
    k = np.arange(-folds, folds + 1)[:, None] * 2 * math.pi / dt
    return dryden_psd(np.abs(np.asarray(omega) + k), length, sigma, airspeed,
                      longitudinal).sum(axis=0)


def _lower_gamma(n: int, x: float) -> float:
    """1 - e^-x sum_{k<=n} x^k / k! (the regularised lower incomplete gamma P(n+1, x)),
    without the cancellation of that difference for small x."""
    if x > 1.0:
        return 1.0 - math.exp(-x) * sum(x**k / math.factorial(k) for k in range(n + 1))
    term, total = x ** (n + 1) / math.factorial(n + 1), 0.0
    for k in range(n + 2, n + 40):     # x <= 1: the terms fall faster than 1 / k!
        total += term
        term *= x / k
    return math.exp(-x) * total


class DrydenFilter:
    """The exact discretisation of the three shaping filters for step `dt` (s) at airspeed V.

    State (5,) per world: u's first-order lag and the cascade of two lags of v and of w
    ((1 + sqrt(3) T s) / (1 + T s)^2 = sqrt(3) / (1 + T s) + (1 - sqrt(3)) / (1 + T s)^2),
    each driven by unit white noise (E[n(t) n(t')] = pi delta(t - t'), the density that gives
    |H|^2 as the one-sided PSD of the output) and scaled by sqrt(T / pi), so that with
    h = dt / T the states need only h: x' = transition x + noise_factor n, n ~ N(0, I_5).
    transition: the filters' matrix exponential over dt, exp(-h) [[1, 0], [h, 1]] per
    cascade. noise: the covariance of the impulse response integrated over dt.
    stationary: the states' covariance at equilibrium (noise over an infinite step).
    output (3, 5): (u, v, w) = output @ state.
    """

    def __init__(self, lengths: FloatArray, sigmas: FloatArray, airspeed: float, dt: float):
        self.transition = np.zeros((STATES, STATES))
        self.noise = np.zeros((STATES, STATES))
        self.stationary = np.zeros((STATES, STATES))
        self.output = np.zeros((3, STATES))
        h_u = dt * airspeed / lengths[0]
        self.transition[0, 0] = math.exp(-h_u)
        self.noise[0, 0] = -math.expm1(-2 * h_u) / 2
        self.stationary[0, 0] = 0.5
        self.output[0, 0] = sigmas[0] * math.sqrt(2.0)
        root3 = math.sqrt(3.0)
        for axis, first in ((1, 1), (2, 3)):
            h = dt * airspeed / lengths[axis]
            block = slice(first, first + 2)
            self.transition[block, block] = math.exp(-h) * np.array([[1.0, 0.0], [h, 1.0]])
            # integrals of s^k e^(-2 s) over [0, h]: k! / 2^(k+1) P(k+1, 2h)
            i0, i1, i2 = (math.factorial(k) / 2 ** (k + 1) * _lower_gamma(k, 2 * h)
                          for k in range(3))
            self.noise[block, block] = [[i0, i1], [i1, i2]]
            self.stationary[block, block] = [[0.5, 0.25], [0.25, 0.25]]
            self.output[axis, block] = sigmas[axis] * np.array([root3, 1.0 - root3])
        self.noise_factor = np.linalg.cholesky(self.noise)
        self.stationary_factor = np.linalg.cholesky(self.stationary)


def _product(rows: FloatArray, matrix: FloatArray) -> FloatArray:
    """rows (R, J) @ matrix (J, K) summed over j in order: a row's bits whatever R (a BLAS
    product picks its kernel, and with it the rounding, by the shapes)."""
    out = rows[:, 0, None] * matrix[0]
    for j in range(1, matrix.shape[0]):
        out = out + rows[:, j, None] * matrix[j]
    return out


def turbulence_axes(wind: tuple[float, float, float]) -> FloatArray:
    """Rows: the world-frame unit vectors of u (along the horizontal mean wind, world x
    without one), v (horizontal, w x u) and w (up)."""
    u = np.array([wind[0], wind[1], 0.0])
    norm = float(np.hypot(u[0], u[1]))
    u = u / norm if norm > 1e-9 else np.array([1.0, 0.0, 0.0])
    up = np.array([0.0, 0.0, 1.0])
    return np.stack([u, np.cross(up, u), up])


class WeatherState:
    """The turbulence and gusts of B worlds, advanced one env step of `dt` at a time.

    dt and wind (the mean wind, ``PhysicsConfig.wind``) are in the env's units, read as
    config.units says (the module's docstring): step_seconds is dt in seconds, speed_scale
    the m/s of the env's speed unit, airspeed (V) and axes come from the wind in m/s.
    velocity (B, 3): the air's velocity (the env's units, world frame, about the mean wind)
    at each world's current time. time (B,): seconds since the world's reset. gust_onset
    (B,): the time (s) of the world's latest gust onset (NaN: none yet); gust_direction
    (B, 3): its unit direction.
    A world starts (``reset``) with the filters drawn from their stationary distribution
    and no gust. seed: the worlds' streams come from (WeatherConfig.seed, seed) (None: from
    WeatherConfig.seed alone); ``reseed`` changes it world by world.
    """

    def __init__(self, config: WeatherConfig, wind: tuple[float, float, float], dt: float,
                 num_worlds: int, seed: int | None = None):
        if isinstance(num_worlds, bool) or not isinstance(num_worlds, int) or num_worlds < 1:
            raise ValueError(f"WeatherState: num_worlds must be an integer >= 1, got "
                             f"{num_worlds!r}")
        if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"WeatherState: dt must be a positive step (the env's time "
                             f"units), got {dt!r}")
        _check_seed(seed)
        self.config, self.dt, self.num_worlds = config, float(dt), num_worlds
        paper = config.units == "paper"
        self.speed_scale = DELIVERY_SPEED_SCALE if paper else 1.0
        self.step_seconds = self.dt * (DELIVERY_SCALE / DELIVERY_SPEED_SCALE if paper else 1.0)
        wind = tuple(w * self.speed_scale for w in wind)
        self.airspeed = max(math.hypot(*wind), config.airspeed_floor)
        lengths, sigmas = dryden_scales(config.altitude, config.intensity)
        self.filter = DrydenFilter(lengths, sigmas, self.airspeed, self.step_seconds)
        self.axes = turbulence_axes(wind)
        self._to_world = self.filter.output.T @ self.axes     # (STATES, 3): state -> air
        self.gust_duration = 2 * config.gust_length / self.airspeed
        if (config.gust_rate > 0 and config.gust_amplitude > 0
                and self.gust_duration < 2 * self.step_seconds):
            raise ValueError(f"WeatherConfig.gust_length: a gust lasts 2 d_m / V = "
                             f"{self.gust_duration:g} s, less than two steps of "
                             f"{self.step_seconds:g} s (the field is sampled once per step)")
        b = num_worlds
        self.episodes = np.zeros(b, dtype=np.int64)
        self.time = np.zeros(b)
        self.state = np.zeros((b, STATES))
        self.gust_onset = np.full(b, np.nan)
        self.gust_direction = np.zeros((b, 3))
        self.velocity = np.zeros((b, 3))
        self._normals = np.zeros((b, BLOCK, NORMALS))
        self._waits = np.zeros((b, BLOCK))
        self._cursor = np.full(b, -1, dtype=np.int64)   # -1: never reset
        self._seeds: list[int | None] = [seed] * b
        self._generators: list[np.random.Generator | None] = [None] * b
        # each stream's state at episode 0; None: the next reset seeds a new stream
        self._origins: list[dict | None] = [None] * b
        self._previous: tuple | None = None             # what undo_step restores

    def reseed(self, seed: int | None, worlds: np.ndarray | None = None) -> None:
        """The next episode of each of `worlds` (default: all) is episode 0 of the stream of
        (WeatherConfig.seed, seed) (None: WeatherConfig.seed alone), as in a new
        WeatherState of that seed; their current episodes fly on."""
        _check_seed(seed)
        for b in (range(self.num_worlds) if worlds is None else np.asarray(worlds).tolist()):
            self._seeds[b], self._origins[b] = seed, None
            self.episodes[b] = 0

    def _stream(self, b: int, seed: int | None) -> np.random.Generator:
        """A new generator at the start of world b's stream of `seed`."""
        entropy = self.config.seed if seed is None else (self.config.seed, seed)
        return np.random.Generator(np.random.PCG64(
            np.random.SeedSequence(entropy, spawn_key=(b,))))

    def reset(self, worlds: np.ndarray | None = None) -> None:
        """Start the next episode of each of `worlds` (default: all): its own generator,
        the filters drawn from their stationary distribution, no gust, time 0."""
        rows = np.arange(self.num_worlds) if worlds is None else np.asarray(worlds)
        for b in rows.tolist():
            rng = self._generators[b]
            if self._origins[b] is None:
                rng = self._stream(b, self._seeds[b])
                self._generators[b], self._origins[b] = rng, rng.bit_generator.state
            else:
                rng.bit_generator.state = self._origins[b]
            rng.bit_generator.advance(int(self.episodes[b]) * EPISODE_SPAN)
            self.state[b] = self.filter.stationary_factor @ rng.standard_normal(STATES)
            self._refill(b)
        self.episodes[rows] += 1
        self._previous = None
        self.time[rows] = 0.0
        self.gust_onset[rows] = np.nan
        self.gust_direction[rows] = 0.0
        self.velocity[rows] = self._velocity(rows)

    @property
    def started(self) -> np.ndarray:
        """(B,) bool: the worlds ``reset`` has started."""
        return self._cursor >= 0

    def _refill(self, b: int) -> None:
        rng = self._generators[b]
        rng.standard_normal(out=self._normals[b])
        rng.standard_exponential(out=self._waits[b])
        self._cursor[b] = 0

    def step(self) -> FloatArray:
        """Advance every world by one step; returns the new ``velocity`` (B, 3)."""
        if not self.started.all():
            raise RuntimeError("WeatherState: call reset() for every world before step()")
        self._previous = (self.state, self.time, self.gust_onset.copy(),
                          self.gust_direction.copy(), self.velocity)
        for b in np.flatnonzero(self._cursor == BLOCK).tolist():
            self._refill(b)
        rows = np.arange(self.num_worlds)
        normals = self._normals[rows, self._cursor]                        # (B, NORMALS)
        waits = self._waits[rows, self._cursor]
        self._cursor += 1
        f = self.filter
        self.state = (_product(self.state, f.transition.T)
                      + _product(normals[:, :STATES], f.noise_factor.T))
        start, end = self.time, self.time + self.step_seconds
        cfg = self.config
        if cfg.gust_rate > 0 and cfg.gust_amplitude > 0:
            # the world is free of a gust from the end of its last one (memoryless onsets)
            free = np.fmax(start, self.gust_onset + self.gust_duration)
            onset = free + waits / cfg.gust_rate
            new = onset < end
            direction = normals[new, STATES:]
            self.gust_direction[new] = direction / np.linalg.norm(direction, axis=1,
                                                                  keepdims=True)
            self.gust_onset[new] = onset[new]
        self.time = end
        self.velocity = self._velocity(rows)
        return self.velocity

    def undo_step(self) -> None:
        """Take back the last ``step`` (a physics step that MuJoCo refused): the worlds fly
        on as if it had not been made. A block drawn by that step stays, its cursor at 0:
        the same draws as drawing it again."""
        if self._previous is None:
            raise RuntimeError("WeatherState.undo_step: no step to undo")
        self.state, self.time, self.gust_onset, self.gust_direction, self.velocity = (
            self._previous)
        self._cursor -= 1
        self._previous = None

    _ARRAYS = (("episodes", np.int64, ()), ("time", np.float64, ()),
               ("state", np.float64, (STATES,)), ("gust_onset", np.float64, ()),
               ("gust_direction", np.float64, (3,)), ("velocity", np.float64, (3,)),
               ("_normals", np.float64, (BLOCK, NORMALS)), ("_waits", np.float64, (BLOCK,)),
               ("_cursor", np.int64, ()))
    """The per-world arrays of ``state_dict``: attribute, dtype, shape after (B,)."""

    def state_dict(self) -> dict:
        """Everything the worlds' next steps draw from, as arrays, lists and plain values
        (copies): the filters, gusts, clocks, episode counts, the current blocks of draws
        and each world's generator state and seed. ``load_state_dict`` flies on from it
        bit for bit."""
        return {"version": STATE_VERSION, "num_worlds": self.num_worlds,
                "config": dataclasses.asdict(self.config), "dt": self.dt,
                "airspeed": self.airspeed, "axes": self.axes.copy(),
                **{name.lstrip("_"): getattr(self, name).copy() for name, _, _ in self._ARRAYS},
                "seeds": list(self._seeds),
                "seeded": [origin is not None for origin in self._origins],
                "generators": [None if rng is None else rng.bit_generator.state
                               for rng in self._generators]}

    def load_state_dict(self, saved: dict) -> None:
        """Fly on from a ``state_dict`` of a WeatherState of the same config, wind, dt and
        number of worlds: ``write_state(checked_state(saved))``."""
        self.write_state(self.checked_state(saved))

    def checked_state(self, saved: dict) -> dict:
        """What ``write_state`` writes, checked (a caller that loads more than the weather
        checks everything before it writes anything): a state of another weather, a missing
        key, an array of another shape or type or a generator state that PCG64 refuses is
        one ValueError naming it, and nothing changes."""
        if not isinstance(saved, dict):
            raise ValueError(f"a weather state is a dict (from state_dict), got "
                             f"{type(saved).__name__}")
        if saved.get("version") != STATE_VERSION:
            raise ValueError(f"weather state version {saved.get('version')!r} is not "
                             f"{STATE_VERSION}")
        keys = ("num_worlds", "config", "dt", "airspeed", "axes", "seeds", "seeded",
                "generators", *(name.lstrip("_") for name, _, _ in self._ARRAYS))
        missing = [key for key in keys if key not in saved]
        if missing:
            raise ValueError(f"saved weather misses the key {missing[0]!r}")
        b = self.num_worlds
        mine = {"num_worlds": b, "config": dataclasses.asdict(self.config), "dt": self.dt,
                "airspeed": self.airspeed}
        for key, value in mine.items():
            if saved[key] != value:
                raise ValueError(f"saved weather has {key}={saved[key]!r}, this weather "
                                 f"{value!r}")
        if not np.array_equal(np.asarray(saved["axes"]), self.axes):
            raise ValueError("saved weather has other turbulence axes (another mean wind)")
        arrays = {}
        for name, dtype, shape in self._ARRAYS:
            value = saved[name.lstrip("_")]
            if (not isinstance(value, np.ndarray) or value.dtype != dtype
                    or value.shape != (b, *shape)):
                raise ValueError(f"saved weather {name.lstrip('_')} must be a {dtype.__name__} "
                                 f"array of shape {(b, *shape)}")
            arrays[name] = value.copy()
        if not ((arrays["_cursor"] >= -1) & (arrays["_cursor"] <= BLOCK)).all():
            raise ValueError(f"saved weather cursor must lie in [-1, {BLOCK}]")
        lists = {key: saved[key] for key in ("seeds", "seeded", "generators")}
        for key, value in lists.items():
            if not isinstance(value, list) or len(value) != b:
                raise ValueError(f"saved weather {key} must be a list of {b} entries")
        for seed in lists["seeds"]:
            _check_seed(seed)
        generators: list[np.random.Generator | None] = []
        origins: list[dict | None] = []
        for world, (state, seeded) in enumerate(zip(lists["generators"], lists["seeded"],
                                                    strict=True)):
            if (state is None) != (arrays["_cursor"][world] < 0) or (state is None and seeded):
                raise ValueError(f"saved weather world {world}: its generator, cursor and "
                                 "seeding disagree")
            if state is None:
                generators.append(None)
                origins.append(None)
                continue
            rng = np.random.Generator(np.random.PCG64())
            try:
                rng.bit_generator.state = state
            except (TypeError, ValueError, KeyError) as error:
                raise ValueError(f"saved weather world {world}: not a PCG64 state "
                                 f"({' '.join(str(error).split())})") from None
            generators.append(rng)
            origins.append(None)
        seeds = list(lists["seeds"])
        for world, seeded in enumerate(lists["seeded"]):
            if seeded:
                origins[world] = self._stream(world, seeds[world]).bit_generator.state
        return {"arrays": arrays, "seeds": seeds, "generators": generators, "origins": origins}

    def write_state(self, checked: dict) -> None:
        """Fly on from a ``checked_state``."""
        for name, value in checked["arrays"].items():
            setattr(self, name, value)
        self._seeds, self._generators = checked["seeds"], checked["generators"]
        self._origins, self._previous = checked["origins"], None

    def _velocity(self, rows: np.ndarray) -> FloatArray:
        """The air's velocity of `rows` in the env's units: the field in m/s over
        speed_scale."""
        air = _product(self.state[rows], self._to_world)                       # (rows, 3)
        onset = self.gust_onset[rows]
        blowing = np.isfinite(onset)
        if blowing.any():
            x = np.where(blowing, self.airspeed * (self.time[rows] - onset), -1.0)
            speed = gust_profile(x, self.config.gust_amplitude, self.config.gust_length)
            air = air + speed[:, None] * self.gust_direction[rows]
        return air / self.speed_scale


class WeatherKinematicBackend(KinematicBackend):
    """Kinematic backend under weather: a UAV's velocity state (what it observes, as a
    multirotor's GNSS/INS does) is over the ground; its commanded acceleration and v_max
    act on its velocity relative to the air, which carries it by the world's air velocity
    averaged over the step's ends (the trapezoid of the integrator):
    u = v - w_k, u' = limit(u + a dt), c' = c + ((u + u') / 2 + (w_k + w_k+1) / 2) dt,
    v' = u' + w_k+1. So a policy's velocity feedback sees the air's drift and can cancel it
    (an air-relative state hid it: the scripted controller arrived 0.33 under light SI
    turbulence, 1.00 now). Each reset world starts its next weather episode; a world never
    reset (a batch that loaded a state saved without the weather) starts its first one at
    its first step."""

    def __init__(self, config: EnvConfig, num_worlds: int):
        super().__init__(config.limits)
        self.weather = WeatherState(config.weather, config.physics.wind, config.limits.dt,
                                    num_worlds)

    def reset_worlds(self, worlds: np.ndarray, positions: FloatArray,
                     velocities: FloatArray) -> None:
        self.weather.reset(worlds)

    def advance(self, positions: FloatArray, velocities: FloatArray, accel: FloatArray,
                flying: np.ndarray) -> tuple[FloatArray, FloatArray, None]:
        """As KinematicBackend.advance on the flying UAVs' air-relative velocities, the
        flying UAVs displaced by the air and given back their velocities over the ground."""
        if not self.weather.started.all():
            self.weather.reset(np.flatnonzero(~self.weather.started))
        before = self.weather.velocity
        after = self.weather.step()
        drift = 0.5 * (before + after) * self.limits.dt                           # (B, 3)
        air = flying[..., None]
        relative = np.where(air, velocities - before[:, None, :], velocities)
        path, v1, contacts = super().advance(positions, relative, accel, flying)
        path[1] = np.where(air, path[1] + drift[:, None, :], path[1])
        return path, np.where(air, v1 + after[:, None, :], velocities), contacts
