"""Frozen configuration dataclasses. Units are the paper's (Table I), not SI.

Every number the simulator uses lives here; override with ``dataclasses.replace``. Every
field is checked at construction (integers are integers and not bools, numbers are real and
finite, tuples have their length, ranges): a bad one is a one-line ValueError naming the
class and the field. Accepted numbers are kept as plain Python ints and floats (numpy
scalars are converted), so a config hashes, pickles and serialises as the defaults do.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field, fields, replace
from typing import NoReturn

INT_MAX = 2**31 - 1
"""Largest value of an integer field (counts and steps fit the int32 and int64 arrays)."""


def _show(value: object) -> str:
    """The repr of a refused value on one line, cut to 80 characters."""
    text = " ".join(repr(value).split())
    return text if len(text) <= 80 else text[:77] + "..."


def _refuse(obj, name: str, want: str) -> NoReturn:
    raise ValueError(f"{type(obj).__name__}.{name} must be {want}, got "
                     f"{_show(getattr(obj, name))}")


def _finite(value: object) -> bool:
    """A real number (not a bool) that is finite as a float."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:              # an int too large for a float
        return False


_SIGNS = {"positive": lambda v: v > 0, "non-negative": lambda v: v >= 0, "finite": lambda v: True}


def _real(obj, *names: str, sign: str = "positive", want: str | None = None,
          within: tuple[float, float] | None = None) -> None:
    """Each field: a finite real number of the sign (a key of _SIGNS) and, given `within`
    = (low, high), in [low, high]; kept as a plain int or float (other real types, numpy
    scalars among them, become floats)."""
    for name in names:
        value = getattr(obj, name)
        if not (_finite(value) and _SIGNS[sign](value)) or (
                within is not None and not within[0] <= value <= within[1]):
            _refuse(obj, name, want or f"a {sign} number")
        if type(value) not in (int, float):
            object.__setattr__(obj, name, float(value))


def _integer(obj, *names: str, low: int = 1, want: str | None = None) -> None:
    """Each field: an integer (not a bool) in [low, INT_MAX], kept as a plain int."""
    for name in names:
        value = getattr(obj, name)
        if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < low:
            _refuse(obj, name, want or f"an integer >= {low}")
        if value > INT_MAX:
            _refuse(obj, name, f"at most {INT_MAX}")
        object.__setattr__(obj, name, int(value))


def _flag(obj, *names: str) -> None:
    for name in names:
        if not isinstance(getattr(obj, name), bool):
            _refuse(obj, name, "True or False")


def _choice(obj, name: str, options: tuple[str, ...]) -> None:
    value = getattr(obj, name)
    if not (isinstance(value, str) and value in options):
        _refuse(obj, name, f"one of {', '.join(options)}")


@dataclass(frozen=True)
class Limits:
    """UAV motion limits and episode length.

    dt: duration of one env step (time units). v_max: speed limit (length/time).
    a_max: acceleration limit (length/time^2). d_safe: two UAVs closer than this collide.
    t_max: steps after which the flying UAVs are truncated.
    """

    dt: float = 1.0
    v_max: float = 1.5
    a_max: float = 0.3
    d_safe: float = 0.4
    t_max: int = 1000

    def __post_init__(self) -> None:
        _real(self, "dt", "v_max", "a_max", "d_safe")
        _integer(self, "t_max", want="an integer >= 1 (steps)")

    @classmethod
    def delivery(cls) -> Limits:
        """The SI regime of a small delivery multirotor (m, s): v_max 15 m/s, a_max 4 m/s^2
        (a tilt of 22 degrees at constant altitude), d_safe 3 m (the paper's 0.4 times
        DELIVERY_SCALE), dt 0.5 s (finer than the paper's 1) and t_max 1000 steps (500 s).
        ``EnvConfig.delivery`` scales the corridors, spawn grid and observation with it."""
        return cls(dt=0.5, v_max=15.0, a_max=4.0, d_safe=0.4 * DELIVERY_SCALE, t_max=1000)


DELIVERY_SCALE = 7.5
"""Length ratio of the SI delivery regime to the paper's units: lengths scale as v_max^2 /
a_max (the distance to stop from full speed), 15^2 / 4 = 56.25 m against 1.5^2 / 0.3 = 7.5."""
DELIVERY_SPEED_SCALE = 10.0
"""Speed ratio of the same: v_max 15 m/s against the paper's 1.5."""


@dataclass(frozen=True)
class CorridorSampling:
    """How routes are drawn (paper III and Table I).

    radius: tube radius r of cylinders and tori. l_min, dl: cylinder length is
    U(l_min, l_min + dl * difficulty) in training, l_min + dl in test mode.
    major_min, major_max: torus major radius R ~ U(major_min, major_max).
    altitude: height of the first entry disc above the floor (for rendering only).
    """

    radius: float = 2.0
    l_min: float = 5.0
    dl: float = 15.0
    major_min: float = 5.0
    major_max: float = 10.0
    altitude: float = 12.0

    def __post_init__(self) -> None:
        _real(self, "radius", "l_min", "dl", "major_min", "major_max", "altitude")
        if self.major_min <= self.radius:
            _refuse(self, "major_min", f"above radius = {self.radius!r} (R > r)")
        if self.major_max < self.major_min:
            _refuse(self, "major_max", f">= major_min = {self.major_min!r}")


@dataclass(frozen=True)
class Rewards:
    """Reward of each event (paper III.4). Signs are part of the value.

    obstacle: hitting a non-cooperative obstacle (not in the paper; the UAV-UAV collision
    penalty by default).
    """

    arrival: float = 160.0
    exit: float = 40.0
    breach: float = -140.0
    collision: float = -80.0
    time: float = -0.2
    liability: float = -10.0
    obstacle: float = -80.0

    def __post_init__(self) -> None:
        _real(self, *(f.name for f in fields(self)), sign="finite")


@dataclass(frozen=True)
class ObservationConfig:
    """What a UAV sees and how features are scaled to order 1.

    sensing_radius: other flying UAVs closer than this are observed (any corridor).
    max_neighbors: tokens per UAV; the nearest are kept, the rest of the rows are padding.
    obstacle_slots: up to this many of the nearest obstacles within the sensing radius get
      a token before any UAV does; the other max_neighbors - (those seen) slots go to the
      nearest of the rest, UAVs and obstacles (tokens stay in distance order). 0: the
      nearest first, whatever their type. In a crowd the budget fills with UAVs and an
      obstacle enters the token set only when it is very near (docs/design.md section 5).
    lookahead: include the next corridor's type and shape (the paper's proposed fix);
      False reproduces the paper's observation (the fields are then zero).
    token_types: add a type one-hot (UAV, static obstacle, mobile obstacle) to every token;
      switched on by EnvConfig whenever obstacles are configured, and settable without
      obstacles (a policy trained with obstacles then flies without them).
    position_scale, radius_scale, major_scale, length_scale: divisors of positions, r, R, l.
    """

    sensing_radius: float = 6.0
    max_neighbors: int = 6
    obstacle_slots: int = 0
    lookahead: bool = True
    token_types: bool = False
    position_scale: float = 10.0
    radius_scale: float = 2.0
    major_scale: float = 10.0
    length_scale: float = 20.0

    def __post_init__(self) -> None:
        _real(self, "sensing_radius", "position_scale", "radius_scale", "major_scale",
              "length_scale")
        _integer(self, "max_neighbors")
        within = f"an integer in [0, max_neighbors={self.max_neighbors}]"
        _integer(self, "obstacle_slots", low=0, want=within)
        if self.obstacle_slots > self.max_neighbors:
            _refuse(self, "obstacle_slots", within)
        _flag(self, "lookahead", "token_types")

    @classmethod
    def unified(cls) -> ObservationConfig:
        """The one layout that flies every scenario (docs/design.md section 5): 10 tokens, of
        which the 3 nearest obstacles within the radius keep theirs, type flags on (UAV,
        static, mobile), lookahead on. The HTransRL scenarios' observation and the mixture
        trainer's; a policy of it flies the scenarios without obstacles in it too
        (``policies.env_config_for``)."""
        return cls(max_neighbors=10, obstacle_slots=3, token_types=True)


@dataclass(frozen=True)
class SpawnConfig:
    """Where UAVs start: a hexagonal grid on the entry disc, layers staggered in depth.

    spacing: grid pitch (must exceed d_safe). margin: distance kept from the wall.
    depth: first layer's distance behind the entry plane; layer_gap between layers.
    max_layers: how many layers may be used before an N is refused.
    """

    spacing: float = 0.6
    margin: float = 0.6
    depth: float = 0.05
    layer_gap: float = 0.6
    max_layers: int = 3

    def __post_init__(self) -> None:
        _real(self, "spacing", "margin", "depth", "layer_gap")
        _integer(self, "max_layers")


INTEGRATORS = ("Euler", "implicit", "implicitfast", "RK4")
BODIES = ("point", "quadrotor")
GRAVITY = 9.81
"""MuJoCo's default gravity (m/s^2), which a quadrotor's rotors must carry."""
QUADROTOR_DEFAULTS = {"timestep": 0.04, "substeps": 25, "integrator": "RK4", "mass": 0.027,
                      "lag": 0.02, "max_thrust": 2.25 * 0.027 * GRAVITY / 4}
"""What PhysicsConfig(body="quadrotor") takes for the fields left unset: the Crazyflie 2 class
airframe of ``control.Airframe.crazyflie`` (27 g, thrust-to-weight 2.25: 0.149 N per rotor,
0.02 s motor lag; sources in mjcorridor/control.py) flown by its controller at 25 Hz, once
per RK4 substep of 0.04 (stable up to 0.05, see ``physics.check_timing``)."""
DELIVERY_QUADROTOR = {"timestep": 0.02, "substeps": 25, "integrator": "RK4", "mass": 1.52,
                      "lag": 0.025, "max_thrust": 5.84e-6 * 1100.0**2}
"""A heavier airframe, the PX4 SITL Iris quadrotor (PX4 sitl_gazebo models/iris/iris.sdf):
1.5 kg body and four 5 g rotors; per rotor thrust motorConstant * maxRotVelocity^2 = 5.84e-6
* 1100^2 = 7.07 N (thrust-to-weight 1.90); motor time constant 0.025 s (the sdf's
timeConstantDown; up is 0.0125). Flown at 50 Hz, 25 RK4 substeps per env step of
Limits.delivery(). The physics backend scales the Crazyflie's inertia to the mass
(``control.Airframe.crazyflie``): the Iris's inertia (0.029, 0.029, 0.055) kg m^2 and arms
are not modelled, so its attitude responds as fast as a Crazyflie's."""
POINT_DEFAULTS = {"timestep": 0.05, "substeps": 20, "integrator": "RK4", "mass": 1.0,
                  "lag": 0.0, "max_thrust": None}
CRAZYFLIE_DRAG = {"body_drag": 1.0e-3, "rotor_drag": 7.0e-3}
"""The air-relative drag (PhysicsConfig fields, N per m/s) of the Crazyflie 2 class airframe
(docs/weather.md): rotor drag 4 k_d omega_hover = 4 x 1.025e-6 x 1,697 rad/s (RotorPy's
Crazyflie k_d, from Forster's system identification, at the hover speed of 27 g with k_eta
= 2.3e-8); body drag 1/2 rho C_D A |v| with C_D = 1 and A = 1.5 cm^2 at 1 m/s."""
IRIS_DRAG = {"body_drag": 0.075, "rotor_drag": 0.258}
"""The same of the PX4 SITL Iris (DELIVERY_QUADROTOR): rotor drag 4 x 8.06428e-5 (the sdf's
rotorDragCoefficient) x 799 rad/s (hover: sqrt(m g / (4 x 5.84e-6))); body drag PX4 SIH's
parasitic 0.01 N/(m/s)^2 (RotorPy's sihsim_quadx) linearised at 7.5 m/s, half v_max."""


@dataclass(frozen=True)
class PhysicsConfig:
    """MuJoCo backend options.

    body: "point" (a gravity-compensated sphere pushed by three world-frame forces) or
      "quadrotor" (a free body with four rotors under real gravity, flown by the flight
      controller of ``mjcorridor.control`` at every substep; units read as m, s, kg, N).
    timestep: MuJoCo step (time units); substeps per env step, so timestep * substeps
      should equal Limits.dt. integrator: one of INTEGRATORS. mass: UAV mass.
    lag: actuator time constant (0 = none; first-order filter on the force, on each rotor's
      thrust for a quadrotor).
    drag: fluid density for MuJoCo's inertia-box drag model (0 = none), against the
      constant wind only.
    wind: wind velocity (x, y, z) of the medium (any sequence of 3 numbers, kept as a tuple
      of floats).
    body_drag: the air-relative drag of the body, F = -body_drag (v - v_air), N per m/s
      (0 = none), v_air the wind plus EnvConfig.weather (docs/weather.md).
    rotor_drag: quadrotor only, the rotor drag of the four rotors together, F = -rotor_drag
      R diag(1, 1, 0) R^T (v - v_air), N per m/s (0 = none). CRAZYFLIE_DRAG and IRIS_DRAG
      hold both of the airframes; PhysicsConfig.delivery() has the Iris's.
    threads: rollout threads stepping the worlds (0 = os.cpu_count(); never more than
      the number of worlds). Results do not depend on it.
    max_thrust: quadrotor only, the thrust limit of each rotor (N); 4 max_thrust must lift
      mass * GRAVITY. max_tilt: quadrotor only, the largest tilt (degrees) of the body z
      axis from vertical that the controller asks for.
    timestep, substeps, integrator, mass, lag and max_thrust left unset (None) take the
    body's defaults: POINT_DEFAULTS (0.05 x 20, RK4, mass 1, no lag) or QUADROTOR_DEFAULTS.
    """

    timestep: float | None = None
    substeps: int | None = None
    integrator: str | None = None
    mass: float | None = None
    lag: float | None = None
    drag: float = 0.0
    wind: tuple[float, float, float] = (0.0, 0.0, 0.0)
    threads: int = 0
    body: str = "point"
    max_thrust: float | None = None
    max_tilt: float = 30.0
    body_drag: float = 0.0
    rotor_drag: float = 0.0

    def __post_init__(self) -> None:
        _choice(self, "body", BODIES)
        defaults = QUADROTOR_DEFAULTS if self.body == "quadrotor" else POINT_DEFAULTS
        for name, value in defaults.items():
            if getattr(self, name) is None:
                object.__setattr__(self, name, value)
        _real(self, "timestep", "mass")
        _integer(self, "substeps")
        _choice(self, "integrator", INTEGRATORS)
        _real(self, "lag", "drag", "body_drag", "rotor_drag", sign="non-negative")
        if self.rotor_drag > 0 and self.body != "quadrotor":
            raise ValueError(f"PhysicsConfig.rotor_drag: a point body has no rotors (got "
                             f"{self.rotor_drag!r}); use body_drag")
        _integer(self, "threads", low=0, want="an integer >= 0 (0 = all cores)")
        self._check_wind()
        if self.max_thrust is not None:
            _real(self, "max_thrust")
        _real(self, "max_tilt", want="in (0, 90) degrees")
        if not self.max_tilt < 90:
            _refuse(self, "max_tilt", "in (0, 90) degrees")
        if self.body == "quadrotor":
            ratio = 4 * self.max_thrust / (self.mass * GRAVITY)
            if ratio < 1:
                raise ValueError(f"PhysicsConfig: thrust-to-weight ratio 4 max_thrust / "
                                 f"(mass g) = {ratio:.3g} is below 1 (max_thrust "
                                 f"{self.max_thrust!r} N, mass {self.mass!r} kg): the "
                                 "quadrotor cannot hover")

    def _check_wind(self) -> None:
        """wind: three finite numbers (any sequence of them), kept as a tuple of floats."""
        try:
            parts = tuple(self.wind)
        except TypeError:              # not iterable
            parts = None
        if parts is None or len(parts) != 3 or not all(map(_finite, parts)):
            _refuse(self, "wind", "3 finite numbers (x, y, z)")
        object.__setattr__(self, "wind", tuple(float(w) for w in parts))

    @classmethod
    def ideal(cls) -> PhysicsConfig:
        """RK4, one MuJoCo step per env step, no lag/drag/wind: equals kinematic mode."""
        return cls(timestep=1.0, substeps=1, integrator="RK4")

    @classmethod
    def realistic(cls) -> PhysicsConfig:
        """20 substeps of 0.05, 0.1 actuator lag, light drag in still air."""
        return cls(timestep=0.05, substeps=20, integrator="RK4", lag=0.1, drag=0.05)

    @classmethod
    def quadrotor(cls) -> PhysicsConfig:
        """Crazyflie 2 class quadrotors (QUADROTOR_DEFAULTS) in still air without drag."""
        return cls(body="quadrotor")

    @classmethod
    def delivery(cls, body: str = "quadrotor") -> PhysicsConfig:
        """Physics for Limits.delivery() (env step 0.5 s): the DELIVERY_QUADROTOR airframe
        with IRIS_DRAG, or a point body of the same mass in 20 RK4 substeps of 0.025 s whose
        body drag is the level Iris's horizontal drag (body and rotors)."""
        if body == "quadrotor":
            return cls(body="quadrotor", **DELIVERY_QUADROTOR, **IRIS_DRAG)
        return cls(body=body, timestep=0.025, substeps=20, mass=DELIVERY_QUADROTOR["mass"],
                   body_drag=IRIS_DRAG["body_drag"] + IRIS_DRAG["rotor_drag"])

    @classmethod
    def preset(cls, name: str) -> PhysicsConfig:
        """The PhysicsConfig of a PHYSICS_PRESETS name: "default" (PhysicsConfig()),
        "ideal", "realistic" or "quadrotor" (the classmethods of those names)."""
        if name not in PHYSICS_PRESETS:
            raise ValueError(f"physics preset must be one of {', '.join(PHYSICS_PRESETS)}, "
                             f"got {name!r}")
        return cls() if name == "default" else getattr(cls, name)()


PHYSICS_PRESETS = ("default", "ideal", "realistic", "quadrotor")
"""Names of ``PhysicsConfig.preset`` (the command-line tools' ``--physics``)."""


@dataclass(frozen=True)
class ObstacleConfig:
    """Non-cooperative obstacles (the HTransRL setting): points that ignore UAVs and walls.

    static, mobile: obstacles per world (0 = none). radius: obstacle radius (0 = a point);
      a UAV hits one when closer than Limits.d_safe + radius.
    clearance: no static obstacle (and no mobile one's start) is placed closer than this
      to the centre of the route's first entry disc. The default 3.0 clears the spawn grid
      of SpawnConfig's defaults (points within about 1.9 of that centre: r - margin = 1.4
      across, up to depth + 2 layer gaps = 1.25 behind) by d_safe plus the 0.15 a UAV at
      rest can move in its first step, with about 0.5 to spare.
    jitter: std (per axis, per env step) of a static obstacle's random displacement about
      its home point (0 = fixed); HTransRL's +-0.005 uniform is a std of about 0.003.
    speed_min, speed_max: a mobile obstacle's speed is U(speed_min, speed_max), drawn at
      reset and again at each waypoint (HTransRL's redraw range).
    margin: mobile waypoints (and starts) are uniform in the box of the route's corridor
      anchors and disc centres enlarged by this on every side (HTransRL: 10).
    """

    static: int = 0
    mobile: int = 0
    radius: float = 0.0
    clearance: float = 3.0
    jitter: float = 0.0
    speed_min: float = 0.5
    speed_max: float = 2.0
    margin: float = 10.0

    def __post_init__(self) -> None:
        _integer(self, "static", "mobile", low=0, want="a non-negative integer")
        _real(self, "radius", "clearance", "jitter", "speed_min", "speed_max", "margin",
              sign="non-negative")
        if self.speed_min > self.speed_max:
            raise ValueError(f"ObstacleConfig.speed_min ({self.speed_min!r}) must be <= "
                             f"speed_max ({self.speed_max!r})")
        if self.mobile > 0 and self.speed_max <= 0:
            raise ValueError("ObstacleConfig.speed_max must be positive when mobile > 0, "
                             f"got {self.speed_max!r}")

    @property
    def count(self) -> int:
        """Obstacles per world, M = static + mobile."""
        return self.static + self.mobile


SCHEDULES = ("together", "waves", "poisson")


@dataclass(frozen=True)
class TrafficConfig:
    """When UAVs depart (docs/design.md section 14). Steps are env steps.

    schedule: "together" (all N at step 0: the paper's episodes, the default), "waves"
      (`size` UAVs every `interval` steps) or "poisson" (departures at a mean `rate` per
      step, exponential gaps, seeded). A due UAV departs only when its spawn point is clear;
      until then it is WAITING, and the wait is its delay.
    size, interval: a wave's UAV count and the steps between waves (schedule "waves").
    rate: mean departures per step (schedule "poisson").
    continuous: a world runs `horizon` steps and a slot whose flight has ended queues the
      next departure of the schedule, so N slots carry a stream (CorridorBatch, the trainer
      and the evaluator; the PettingZoo env keeps one flight per agent). Without it an
      episode is the N slots' one flight each, ended at Limits.t_max as before.
    horizon: steps of a continuous world.
    """

    schedule: str = "together"
    size: int = 1
    interval: int = 10
    rate: float = 0.1
    continuous: bool = False
    horizon: int = 1000

    def __post_init__(self) -> None:
        _choice(self, "schedule", SCHEDULES)
        _integer(self, "size", "interval", "horizon")
        _real(self, "rate", want="a positive number (departures per step)")
        _flag(self, "continuous")

    @property
    def staggered(self) -> bool:
        """False for the paper's episodes (together, not continuous): no traffic state."""
        return self.continuous or self.schedule != "together"

    @property
    def inflow(self) -> float | None:
        """Departures per step the schedule asks for (waves: size / interval, poisson: rate;
        together: None, it refills freed slots at once)."""
        if self.schedule == "waves":
            return self.size / self.interval
        return self.rate if self.schedule == "poisson" else None


SAFETY_MODES = ("none", "cbf", "rta")


@dataclass(frozen=True)
class SafetyConfig:
    """The runtime-assurance layer of ``mjcorridor.safety`` (docs/safety.md).

    mode: "none" (actions pass unchanged, the default), "cbf" (the minimal change of the
      commanded acceleration that meets the barrier constraints) or "rta" (a monitor, a
      recovery controller and a switch with hysteresis, ASTM F3269 pattern).
    margin: distance kept beyond d_safe (pairs, obstacles) and inside the wall and the entry
      plane (length units). gamma: discrete-time barrier rate in (0, 1] (1: only
      h(x') >= 0; smaller: the barrier may shrink by at most that share per step).
    brake: share of a_max (in (0, 1]) each linearised barrier of the QP assumes for braking.
    max_pairs, max_obstacles: the nearest flying UAVs and obstacles within the sensing radius
      that get a constraint of the QP (0: none).
    iterations: most Dykstra sweeps of the QP per step. The QP only proposes a candidate:
      the certificate (every sensed UAV and obstacle, `margin`) decides what is flown.
    horizon: steps the RTA monitor looks ahead; hold: clear steps before the RTA switch
      hands a UAV back to its policy.
    """

    mode: str = "none"
    margin: float = 0.05
    gamma: float = 1.0
    brake: float = 0.5
    max_pairs: int = 8
    max_obstacles: int = 4
    iterations: int = 30
    horizon: int = 3
    hold: int = 3

    def __post_init__(self) -> None:
        _choice(self, "mode", SAFETY_MODES)
        _real(self, "margin", sign="non-negative")
        _real(self, "gamma", "brake", want="a number in (0, 1]", within=(0, 1))
        _integer(self, "max_pairs", "max_obstacles", low=0, want="a non-negative integer")
        _integer(self, "iterations", "horizon")
        _integer(self, "hold", low=0, want="a non-negative integer (steps)")


INTENSITIES = ("none", "light", "moderate", "severe")
"""Dryden turbulence intensities of ``WeatherConfig`` (MIL-F-8785C low altitude: the wind
speed at 20 ft is 15, 30 and 45 knots for light, moderate and severe)."""
LOW_ALTITUDE = (3.048, 304.8)
"""m: the heights (10 to 1000 ft) where MIL-F-8785C's low-altitude model holds."""
WEATHER_UNITS = ("paper", "si")
"""How ``WeatherConfig.units`` reads the env's lengths, speeds and times."""


@dataclass(frozen=True)
class WeatherConfig:
    """Turbulence and gusts (``mjcorridor.weather``, docs/weather.md): inputs in m, s and m/s.

    The constant wind stays ``PhysicsConfig.wind`` (the medium of MuJoCo); it also sets the
    speed at which the frozen turbulence passes (V = max(|wind|, airspeed_floor)) and the
    direction of its longitudinal axis u. Kinematic mode flies the turbulence and gusts as a
    velocity disturbance; physics mode through the UAVs' air-relative drag
    (PhysicsConfig.body_drag, rotor_drag).
    intensity: Dryden turbulence, one of INTENSITIES ("none": no turbulence).
    altitude: height above ground (m) of the scale lengths and intensities, within
      LOW_ALTITUDE (12 m by default; EnvConfig.delivery() has its corridors' 90 m).
    airspeed_floor: the smallest V (m/s) of the shaping filters: with the UAVs hovering and no
      mean wind the frozen field would not change at all (docs/weather.md).
    gust_rate: mean onsets of discrete 1-cosine gusts per second in a world without a gust
      (0 = none). gust_amplitude: peak gust speed V_m (m/s). gust_length: distance d_m (m)
      of frozen air from a gust's onset to its peak; it falls off over another d_m.
    seed: the weather's own seed: world b's e-th episode draws from its own stream (PCG64
      of SeedSequence(seed, spawn_key=(b,)), advanced by e * 2^96), whatever the batch's
      seed, its other worlds and its threads.
    units: how the weather reads the env's lengths, speeds and times (Limits.dt,
      PhysicsConfig.wind) and gives back its air velocity, one of WEATHER_UNITS. "paper"
      (the default): the env is the SI delivery regime shrunk by DELIVERY_SCALE in length
      and DELIVERY_SPEED_SCALE in speed (a paper time unit is DELIVERY_SCALE /
      DELIVERY_SPEED_SCALE = 0.75 s, a paper speed unit 10 m/s); the field is computed in
      SI and its velocity divided by DELIVERY_SPEED_SCALE. "si": the env is in m and s
      (EnvConfig.delivery()).
    """

    intensity: str = "none"
    altitude: float = 12.0
    airspeed_floor: float = 5.0
    gust_rate: float = 0.0
    gust_amplitude: float = 2.0
    gust_length: float = 10.0
    seed: int = 0
    units: str = "paper"

    def __post_init__(self) -> None:
        _choice(self, "intensity", INTENSITIES)
        _choice(self, "units", WEATHER_UNITS)
        low, high = LOW_ALTITUDE
        _real(self, "altitude", want=f"a height in [{low}, {high}] m (10 to 1000 ft)",
              within=LOW_ALTITUDE)
        _real(self, "airspeed_floor", want="a positive speed (m/s)")
        _real(self, "gust_rate", sign="non-negative", want="a non-negative rate (per second)")
        _real(self, "gust_amplitude", sign="non-negative", want="a non-negative speed (m/s)")
        _real(self, "gust_length", want="a positive length (m)")
        _integer(self, "seed", low=0, want="an integer >= 0")

    @property
    def calm(self) -> bool:
        """No turbulence and no gusts: the simulator runs exactly as without weather."""
        return self.intensity == "none" and (self.gust_rate == 0 or self.gust_amplitude == 0)


MODES = ("kinematic", "physics")
BACKENDS = ("numpy", "numba")
"""The step backends: the numpy reference and its compiled kernels (docs/design.md
section 16)."""


@dataclass(frozen=True)
class EnvConfig:
    """Everything that defines an environment.

    safety: the safety filter a policy is flown through (SafetyConfig; default: none).
    weather: turbulence and gusts (WeatherConfig; default: calm).
    backend: how CorridorBatch steps, one of BACKENDS: "numpy" (the reference) or "numba"
      (compiled kernels, the same results; needs numba installed: docs/design.md section
      16). The envs, evaluate() and the trainer build their batches with it.
    """

    limits: Limits = field(default_factory=Limits)
    corridors: CorridorSampling = field(default_factory=CorridorSampling)
    rewards: Rewards = field(default_factory=Rewards)
    observation: ObservationConfig = field(default_factory=ObservationConfig)
    spawn: SpawnConfig = field(default_factory=SpawnConfig)
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    obstacles: ObstacleConfig = field(default_factory=ObstacleConfig)
    traffic: TrafficConfig = field(default_factory=TrafficConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    weather: WeatherConfig = field(default_factory=WeatherConfig)
    backend: str = "numpy"

    @classmethod
    def delivery(cls, body: str = "point", **sections) -> EnvConfig:
        """The SI regime of a small delivery multirotor (Limits.delivery()): every length of
        the default config times DELIVERY_SCALE (corridor radius 15 m, lengths 37.5 to 150
        m, tori of 37.5 to 75 m, first entry disc at 90 m, spawn pitch 4.5 m, sensing radius
        45 m and the observation's divisors), obstacle speeds times DELIVERY_SPEED_SCALE, and
        PhysicsConfig.delivery(body), and a calm WeatherConfig in SI units (units="si") at
        the corridors' 90 m. `sections` replace whole sections (``weather=replace(c.weather,
        ...)``); a weather section in paper units is refused."""
        k = DELIVERY_SCALE
        weather = sections.get("weather")
        if isinstance(weather, WeatherConfig) and weather.units != "si":
            raise ValueError(f"EnvConfig.delivery: the weather section must have units='si' "
                             f"(the regime is in m and s), got {weather.units!r}")

        def scaled(section, *names: str, factor: float = k):
            return replace(section, **{n: getattr(section, n) * factor for n in names})

        base = dict(
            limits=Limits.delivery(),
            corridors=scaled(CorridorSampling(), "radius", "l_min", "dl", "major_min",
                             "major_max", "altitude"),
            observation=scaled(ObservationConfig(), "sensing_radius", "position_scale",
                               "radius_scale", "major_scale", "length_scale"),
            spawn=scaled(SpawnConfig(), "spacing", "margin", "depth", "layer_gap"),
            physics=PhysicsConfig.delivery(body),
            obstacles=scaled(scaled(ObstacleConfig(), "radius", "clearance", "jitter",
                                    "margin"),
                             "speed_min", "speed_max", factor=DELIVERY_SPEED_SCALE),
            weather=WeatherConfig(altitude=CorridorSampling().altitude * k, units="si"))
        return cls(**{**base, **sections})

    def __post_init__(self) -> None:
        _choice(self, "backend", BACKENDS)
        for f in fields(self):
            if f.name == "backend":
                continue
            section = getattr(self, f.name)
            if not isinstance(section, f.default_factory):
                _refuse(self, f.name, f"a {f.default_factory.__name__}")
        if self.spawn.spacing <= self.limits.d_safe:
            raise ValueError(f"SpawnConfig.spacing ({self.spawn.spacing!r}) must exceed "
                             f"Limits.d_safe ({self.limits.d_safe!r})")
        if self.obstacles.count and not self.observation.token_types:
            # obstacles are tokens among the neighbours: the type flags tell them apart
            object.__setattr__(self, "observation",
                               replace(self.observation, token_types=True))
