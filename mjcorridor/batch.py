"""CorridorBatch: B worlds of N UAVs on arrays, stepped by the kinematic or physics backend.

This is the simulator core; ``env.CorridorParallelEnv`` is a thin named view over it with
B = 1, and the trainer and evaluator use it directly. State arrays are exposed read-only.
The batch is the stateful shell over the functions of ``mjcorridor.stepping``: it holds one
``state.BatchState`` (what a step reads and writes) and one ``state.Static`` (what it only
reads), checks what it is given, resets worlds and saves and loads the state.
"""

from __future__ import annotations

import os
from dataclasses import fields, replace
from pathlib import Path

import numpy as np

from . import stepping
from .config import MODES, EnvConfig
from .events import OwnPaths
from .geometry import CYLINDER, TORUS
from .kernels import CELL_UAV_BYTES, require
from .kinematics import KinematicBackend
from .names import (  # noqa: F401  (the status codes are part of the batch's API)
    ARRIVED,
    BREACHED,
    COLLIDED,
    FLYING,
    OBSTACLE,
    STATUS_NAMES,
    TIMEOUT,
    WAITING,
)
from .networks import (
    LAYOUTS,
    Network,
    PackedNetworks,
    RandomNetworks,
    assign_paths,
    from_graph_arrays,
    graph_arrays,
    make_network,
)
from .networks import network as layout_network
from .observations import (
    Observation,
    no_tokens,
    shape_features,
)
from .obstacles import (
    OBSTACLE_ARRAYS,
    ObstacleState,
    checked_state,
    place,
)
from .obstacles import draw as draw_obstacles
from .routes import (
    PackedRoutes,
    Route,
    check_seed,
    parse_spec,
    saved_array,
)
from .spawn import check_capacity, spawn_positions
from .state import SAVED, BatchState, KernelConstants, Static
from .traffic import Traffic

_STATE_FIELDS = frozenset(f.name for f in fields(BatchState))
_STATIC_FIELDS = frozenset(f.name for f in fields(Static))

ROUTE_POOL = 256
"""Routes are drawn this many at a time (one vectorised draw) and handed out on resets."""

# What a batch holds at the peak of a step, for the memory guard of CorridorBatch (the
# sizes are measured against tracemalloc's peak in tests/test_state_edges.py).
PAIR_BYTES = 104
"""Bytes per ordered UAV pair of a world (B N (N - 1) in all) at the peak of a kinematic
step: the cached pair indices (observations.directed_pairs, three int64 per ordered pair;
events.pair_indices, two per unordered pair: 32) and the swept pair test of
events.swept_close_pairs (the two gathered end points of every unordered pair and their
difference, three (2, 3) float64 each: 72). The observation's pair arrays (the squared
distances by coordinate, their sum, the argsort) come after it and are smaller."""
UAV_BYTES = 2048
"""Bytes per UAV: its state, the caches of its current corridor and its measure, its own
state, a step's per-UAV temporaries (actions, accelerations, path, events)."""
TOKEN_BYTES = 160
"""Bytes per UAV and neighbour token (ObservationConfig.max_neighbors): the picked pairs'
differences and their rotation (float64), the tokens and the mask."""
OBSTACLE_PAIR_BYTES = 64
"""Bytes per UAV and obstacle: the (N, M, B) squared distances of the observation and of
obstacles.first_hit_substep's prefilter, their masks."""
SUBSTEP_PAIR_BYTES = 8
"""Physics mode, bytes per ordered UAV pair and substep: MuJoCo's contact sensor output (a
float64 per unordered pair) and the (S, B, N, N) contact flags gathered from it."""
SUBSTEP_UAV_BYTES = 256
"""Physics mode, bytes per UAV and substep: the rollout's states and sensors."""
MODEL_PAIR_BYTES = 512
"""Physics mode, bytes per ordered UAV pair once (not per world): the model's MJCF text and
MuJoCo's model, which has a contact sensor per unordered pair."""
FIXED_BYTES = 4 << 20
"""Bytes a batch needs whatever its size: the route pool (ROUTE_POOL routes, and their
obstacles) and the rejection draws."""


def memory_estimate(num_worlds: int, num_uavs: int, mode: str, config: EnvConfig,
                    backend: str = "numpy") -> int:
    """Bytes a CorridorBatch of `num_worlds` x `num_uavs` needs at the peak of a step (the
    sum of the sizes above; within a small factor above what tracemalloc measures). With
    backend "numba" a kinematic step's pair work is the cell lists of mjcorridor.kernels,
    CELL_UAV_BYTES per UAV, instead of PAIR_BYTES per ordered pair."""
    b, n = int(num_worlds), int(num_uavs)
    pairs = b * n * (n - 1)
    pair_work = (b * n * CELL_UAV_BYTES if backend == "numba" and mode == "kinematic"
                 else pairs * PAIR_BYTES)
    total = (FIXED_BYTES + pair_work
             + b * n * (UAV_BYTES + TOKEN_BYTES * config.observation.max_neighbors
                        + OBSTACLE_PAIR_BYTES * config.obstacles.count))
    if mode == "physics":
        s = config.physics.substeps
        total += pairs * s * SUBSTEP_PAIR_BYTES + b * n * s * SUBSTEP_UAV_BYTES
        total += n * (n - 1) * MODEL_PAIR_BYTES
    return total


def available_memory() -> int | None:
    """Bytes of memory the machine can still give: MemAvailable of /proc/meminfo (Linux:
    free memory and what the kernel can reclaim), else the free physical pages
    (os.sysconf); None where neither is known."""
    try:
        with open("/proc/meminfo") as meminfo:
            for line in meminfo:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def _gib(size: int) -> str:
    return f"{size / 2 ** 30:.3g} GiB"


def check_memory(num_worlds: int, num_uavs: int, mode: str, config: EnvConfig,
                 backend: str = "numpy") -> None:
    """ValueError (one line: B, N, the estimate and the memory available) when a batch's
    ``memory_estimate`` exceeds the machine's ``available_memory`` (the rule: refuse what
    cannot fit now, before anything is allocated); no check where that is unknown."""
    need = memory_estimate(num_worlds, num_uavs, mode, config, backend)
    have = available_memory()
    if have is not None and need > have:
        growth = ("" if backend == "numba" and mode == "kinematic"
                  else " (its UAV pairs grow as N^2 per world)")
        raise ValueError(f"CorridorBatch(num_worlds={num_worlds}, num_uavs={num_uavs}) needs "
                         f"about {_gib(need)} at the peak of a step{growth}, more than the "
                         f"{_gib(have)} of memory available: use fewer worlds or UAVs")


def resolve(route: str | int | Route | None, config: EnvConfig | None, test: bool | None,
            scene: str | Path | None, scenario: str | None
            ) -> tuple[str | int | Route, EnvConfig, bool]:
    """The route, config and test flag of an env: from a scenario (which takes no route,
    config or test of its own), a scene file (its route; a scene with obstacles also
    replaces config.obstacles), or as given (defaults: the paper's route cttc, EnvConfig(),
    training routes)."""
    if scenario is not None:
        given = [name for name, value in (("route", route), ("config", config),
                                          ("test", test), ("scene", scene)) if value is not None]
        if given:
            raise ValueError(f"scenario={scenario!r} sets the route, config and test mode: "
                             f"do not also give {', '.join(given)}")
        from .scenarios import scenario as lookup
        preset = lookup(scenario)
        return preset.route, preset.config, preset.test
    if scene is not None:
        if route is not None:
            raise ValueError("give a scene or a route, not both")
        from .scene import load_scene
        route, obstacles = load_scene(scene)
        if obstacles is not None:        # a scene with obstacles sets EnvConfig.obstacles
            config = replace(config or EnvConfig(), obstacles=obstacles.config)
    return ("cttc" if route is None else route), (config or EnvConfig()), bool(test)


POSITION_BOUND = 1e6
"""Largest coordinate (absolute, paper units) of a position that ``set_state`` and
``load_state_dict`` take: UAVs, obstacles and corridors (routes span tens to hundreds)."""
SPEED_BOUND = 10.0
"""Largest speed that ``set_state`` and ``load_state_dict`` take, in units of Limits.v_max
(of max(v_max, ObstacleConfig.speed_max) for obstacles): kinematic mode never exceeds v_max
and a quadrotor overshoots it a little. With both bounds every observation is finite."""
SIZE_BOUNDS = (1e-6, POSITION_BOUND)
"""The range of a saved corridor's radius, cylinder length and torus major radius."""
ROTATION_TOLERANCE = 1e-6
"""How far a saved rotation may be from orthonormal (and a normal from unit length)."""


def _check_finite(name: str, array: np.ndarray, rows: np.ndarray, what: str = "uav",
                  bound: float = POSITION_BOUND) -> None:
    """ValueError naming the first (world, row) of a (W, M, 3) array with a non-finite
    entry or one beyond +-bound; rows: the worlds of the W rows."""
    for good, problem in ((np.isfinite(array).all(axis=-1), "be finite"),
                          ((np.abs(array) <= bound).all(axis=-1),
                           f"have coordinates within +-{bound:g} (POSITION_BOUND)")):
        if not good.all():
            r, i = map(int, np.argwhere(~good)[0])
            raise ValueError(f"{name} must {problem}: {what}_{i} in world {int(rows[r])} "
                             f"has {array[r, i].tolist()}")


def _check_speeds(name: str, array: np.ndarray, rows: np.ndarray, limit: float) -> None:
    """ValueError naming the first UAV of finite (W, N, 3) velocities faster than limit."""
    with np.errstate(over="ignore"):         # an overflow is an infinite speed: too fast
        fast = np.sqrt(np.sum(array * array, axis=-1)) > limit
    if fast.any():
        r, i = map(int, np.argwhere(fast)[0])
        raise ValueError(f"{name} must be at most {limit:g} long (SPEED_BOUND x v_max): "
                         f"uav_{i} in world {int(rows[r])} has {array[r, i].tolist()}")


def _check_on_path(name: str, index: np.ndarray, length: np.ndarray, rows: np.ndarray
                   ) -> None:
    """ValueError naming the first UAV whose (W, N) corridor index is not a position on its
    own path (below its length); rows: the worlds of the W rows."""
    beyond = index >= length
    if beyond.any():
        r, i = map(int, np.argwhere(beyond)[0])
        raise ValueError(f"{name} must be a position on the UAV's own path: uav_{i} in world "
                         f"{int(rows[r])} has {int(index[r, i])}, its path has "
                         f"{int(length[r, i])} corridors")


def _saved_array(state: dict, name: str, shape: tuple, dtype, integer: bool) -> np.ndarray:
    """routes.saved_array of a saved batch's array, as `dtype` (integers within its range)."""
    value = saved_array(state, name, f"saved batch {name}", shape, integer)
    if integer and value.size and (value.min() < np.iinfo(dtype).min
                                   or value.max() > np.iinfo(dtype).max):
        raise ValueError(f"saved batch {name} holds values outside {np.dtype(dtype)}")
    return value.astype(dtype)


def _checked_routes(name: str, arrays, num_worlds: int | None, k: int) -> PackedRoutes:
    """A PackedRoutes of copies of saved packed arrays (PackedRoutes.arrays) of (B, k)
    corridors (num_worlds None: any B >= 1, a pool); ValueError (one line) naming the first
    field and corridor that no route has: a kind other than cylinder or torus, a value not
    finite, a centre beyond POSITION_BOUND, a rotation or entry frame that is not a rotation,
    a normal that is not a unit vector, a size outside SIZE_BOUNDS, a torus whose major
    radius is not above its radius or whose arc pi/2 - mu is not in [1e-6, pi]."""
    if not isinstance(arrays, dict):
        raise ValueError(f"{name} must be a dict of packed route arrays, got "
                         f"{type(arrays).__name__}")
    for field in PackedRoutes.FIELDS:
        try:
            value = np.asarray(arrays[field]) if field in arrays else None
        except (TypeError, ValueError):
            raise ValueError(f"{name} array {field!r} is not an array") from None
        if value is None or value.dtype.kind not in ("iu" if field == "kind" else "fiu"):
            raise ValueError(f"{name} misses the {'integer' if field == 'kind' else 'real'} "
                             f"array {field!r}")
    shape = np.shape(arrays["kind"])
    if len(shape) != 2 or shape[1] != k or shape[0] < 1 or (num_worlds is not None
                                                           and shape[0] != num_worlds):
        raise ValueError(f"{name} array 'kind' has shape {shape}, expected "
                         f"({'B' if num_worlds is None else num_worlds}, {k})")
    try:
        packed = PackedRoutes.from_arrays(arrays)
    except ValueError as err:
        raise ValueError(f"{name}: {err}") from None
    with np.errstate(all="ignore"):       # the finite checks come first, below
        checks = _route_checks(packed, shape)
    for field, bad, what in checks:
        if bad.any():
            w, c = map(int, np.argwhere(bad)[0])
            raise ValueError(f"{name} {field} of corridor_{c} in world {w} must be {what}")
    return packed


def _norm(v: np.ndarray) -> np.ndarray:
    return np.sqrt(np.sum(v * v, axis=-1))


def _rotation_error(r: np.ndarray) -> np.ndarray:
    """Largest entry of |R R^T - I| of (..., 3, 3) matrices."""
    return np.abs(r @ np.swapaxes(r, -1, -2) - np.eye(3)).max(axis=(-1, -2))


def _route_checks(packed: PackedRoutes, shape: tuple) -> tuple:
    """(field, bad (B, K), what it must be) of `_checked_routes`, in order."""
    torus = packed.kind == TORUS
    low, high = SIZE_BOUNDS
    frame_error = _rotation_error(packed.entry_frame)[:, None] + np.zeros(packed.kind.shape)
    return (
        ("kind", (packed.kind != CYLINDER) & ~torus, "0 (cylinder) or 1 (torus)"),
        *((f, ~np.isfinite(getattr(packed, f)).reshape(shape + (-1,)).all(axis=-1),
           "finite") for f in PackedRoutes.FIELDS if f not in ("kind", "entry_frame")),
        ("entry_frame", ~np.isfinite(packed.entry_frame).all(axis=(-1, -2))[:, None]
         | (frame_error > ROTATION_TOLERANCE) | (np.linalg.det(packed.entry_frame) <= 0)[:, None],
         "a rotation"),
        *((f, (np.abs(getattr(packed, f)) > POSITION_BOUND).any(axis=-1),
           f"within +-{POSITION_BOUND:g}") for f in ("anchor", "entry_center", "exit_center")),
        ("rotation", (_rotation_error(packed.rotation) > ROTATION_TOLERANCE)
         | (np.linalg.det(packed.rotation) <= 0), "a rotation"),
        *((f, np.abs(_norm(getattr(packed, f)) - 1.0) > ROTATION_TOLERANCE, "a unit vector")
          for f in ("entry_normal", "exit_normal")),
        ("radius", (packed.radius < low) | (packed.radius > high), f"in [{low:g}, {high:g}]"),
        ("length", (np.abs(packed.length) > high)
         | (~torus & (packed.length < low)), f"in [{low:g}, {high:g}] for a cylinder, "
         f"within +-{high:g} for a torus"),
        ("major", (np.abs(packed.major) > high) | (torus & (packed.major <= packed.radius)),
         f"above the radius for a torus and within +-{high:g}"),
        ("mu", (np.abs(packed.mu) > np.pi) | (torus & ((0.5 * np.pi - packed.mu < 1e-6)
                                                       | (0.5 * np.pi - packed.mu > np.pi))),
         "in [-pi/2, pi/2 - 1e-6] for a torus, within +-pi"))


def _check_codes(name: str, array: np.ndarray, rows: np.ndarray, high: int, what: str) -> None:
    """ValueError naming the first UAV of a (W, N) integer array outside [0, high)."""
    bad = (array < 0) | (array >= high)
    if bad.any():
        r, i = map(int, np.argwhere(bad)[0])
        raise ValueError(f"{name} must hold {what}: uav_{i} in world {int(rows[r])} "
                         f"has {int(array[r, i])}")


def _read_only(a: np.ndarray) -> np.ndarray:
    view = a.view()
    view.flags.writeable = False
    return view


SAFETY_INFO = ("changed", "correction", "infeasible", "recovering")
"""The safety filter's per-UAV results that a step's info["safety"] holds."""


class CorridorBatch:
    """B independent worlds with N UAVs each.

    route: letters (``"cttc"``), a corridor count (random types per episode), a Route, or a
      corridor network (a ``networks.Network`` or a layout name, ``"net-merge"``,
      ``"net-split"``, ``"net-diamond"``), or ``networks.RandomNetworks`` (a network drawn
      per world and episode by ``make_network``, at the difficulty and test flag): every UAV
      then gets an origin, a destination and a path at reset (``networks.assign_paths``)
      and flies its own path (docs/design.md section 13).
    scene: an MJCF scene file written by ``mjcorridor.scene``; its route is used in every world,
      and its obstacles, if it has any (EnvConfig.obstacles; static ones where it puts them).
    mode: "kinematic" or "physics". test: the paper's test-mode routes.
    difficulty: curriculum zeta in (0, 1] for newly drawn routes (settable between episodes).
    auto_reset: worlds whose UAVs have all ended are reset inside ``step``; their last
      observation is kept in ``info["final_observation"]``.
    config.traffic (TrafficConfig): when the UAVs depart; waves, poisson or continuous flow
      make slots WAITING until their flight departs (docs/design.md section 14), and every
      step's ``info["flights"]`` then holds the records of the flights that ended in it.
    backend: "numpy" (the reference) or "numba" (default: config.backend, EnvConfig's;
      one given here replaces it in the batch's config): the observation neighbours found
      by the compiled cell lists of ``mjcorridor.kernels`` in O(N) per world instead of
      from all pairs, and in kinematic mode the whole step but the observation compiled
      (``mjcorridor.step_kernels``); the same results (docs/design.md section 16). "numba"
      needs numba installed (else one ValueError).
    """

    def __init__(self, num_worlds: int = 1, num_uavs: int = 5,
                 route: str | int | Route | None = None, mode: str = "kinematic",
                 seed: int | None = None, config: EnvConfig | None = None,
                 test: bool | None = None, difficulty: float = 1.0, auto_reset: bool = False,
                 scene: str | Path | None = None, scenario: str | None = None,
                 backend: str | None = None):
        for name, value in (("num_worlds", num_worlds), ("num_uavs", num_uavs)):
            if (isinstance(value, bool) or not isinstance(value, int | np.integer)
                    or value < 1):
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        route, config, test = resolve(route, config, test, scene, scenario)
        if not isinstance(config, EnvConfig):
            raise TypeError(f"config must be an EnvConfig, got {type(config).__name__}")
        if backend is None:
            backend = config.backend
        require(backend)
        if backend != config.backend:
            config = replace(config, backend=backend)
        self.backend = backend
        check_memory(num_worlds, num_uavs, mode, config, backend)
        if isinstance(route, str) and (route in LAYOUTS or route.startswith("net-")):
            route = layout_network(route)   # an unknown layout name raises, listing them
        self.config, self.scenario = config, scenario
        self.route_spec = route
        self._fixed_route = route if isinstance(route, Route) else None
        self.network: Network | None = route if isinstance(route, Network) else None
        """The corridor network every world flies (None: a route per world, or random
        networks: see ``networks``)."""
        self._random_networks = route if isinstance(route, RandomNetworks) else None
        self.num_corridors = (len(route) if self._fixed_route is not None
                              else len(route.corridors) if self.network is not None
                              else route.corridors if self._random_networks is not None
                              else len(parse_spec(route, np.random.default_rng(0))))
        self._pool: PackedRoutes | None = None
        self._pool_next = 0
        self._pool_obstacles: ObstacleState | None = None   # drawn with the pool's routes
        self.difficulty = difficulty
        self.num_worlds, self.num_uavs, self.mode = int(num_worlds), int(num_uavs), mode
        self.test, self.auto_reset = test, auto_reset
        self._check_capacity()
        b, n = self.num_worlds, self.num_uavs
        packed = PackedRoutes(b, self.num_corridors)
        nets: PackedNetworks | None = None
        own_paths: OwnPaths | None = None     # each UAV's path, on a network
        self._world_networks: list[Network] | None = None
        if self.network is not None:
            net = self.network
            nets = PackedNetworks(b, self.num_corridors, len(net.paths),
                                  max(len(q.corridors) for q in net.paths), len(net.origins))
            nets.set_network(np.arange(b), net)
            self._world_networks = [net] * b
        elif self._random_networks is not None:
            spec = self._random_networks
            nets = PackedNetworks(b, spec.corridors, spec.num_origins * (1 + spec.splits),
                                  spec.corridors, spec.num_origins)
            self._world_networks = [None] * b  # type: ignore[list-item]
        if nets is not None:
            packed = nets.corridors
            own_paths = OwnPaths(  # corridor 0 for all until the first reset assigns
                np.zeros((b, n, nets.paths.shape[-1]), dtype=np.int64),
                np.ones((b, n), dtype=np.int64))
        self._path_index = np.zeros((b, n), dtype=np.int64)
        self._origin = np.zeros((b, n), dtype=np.int64)
        self._destination = np.zeros((b, n), dtype=np.int64)
        self._routes: list[Route] = [None] * b  # type: ignore[list-item]
        if mode == "physics":    # it flies config.weather itself (docs/weather.md)
            from .physics import PhysicsBackend
            motion = PhysicsBackend(b, n, self.config)
        elif not self.config.weather.calm:  # turbulence and gusts: mjcorridor/weather.py
            from .weather import WeatherKinematicBackend
            motion = WeatherKinematicBackend(self.config, b)
        else:
            motion = KinematicBackend(self.config.limits)
        # the compiled step is that of KinematicBackend (not of a backend standing in for it)
        compiled = backend == "numba" and type(motion) is KinematicBackend
        self._static = Static(
            self.config, backend, mode, motion, self.num_corridors, packed, nets=nets,
            own_paths=own_paths,
            kernel=KernelConstants.of(self.config, b, n, self.num_corridors) if compiled
            else None)
        obstacles = (ObstacleState.empty(b, self.config.obstacles)
                     if self.config.obstacles.count else None)
        traffic = (Traffic(self.config.traffic, b, n, self.config.limits, self.config.spawn,
                           self._spawn_radius(),
                           1 if nets is None else nets.origin_center.shape[1])
                   if self.config.traffic.staggered else None)
        self._pinned = None  # a scene's static obstacles, fixed in every episode
        if scene is not None and obstacles is not None:
            from .scene import read_obstacles
            self._pinned = read_obstacles(scene, self._fixed_route)
        check_seed(seed, "CorridorBatch")
        if getattr(motion, "weather", None) is not None and seed is not None:
            motion.weather.reseed(seed)   # the weather of reset(seed=seed)
        self._state = BatchState.zeros(b, n, np.random.default_rng(seed), obstacles, traffic)
        self._obs: Observation | None = None
        self._safety = None          # config.safety's filter, flown inside step
        if self.config.safety.mode != "none":
            from .safety import SafetyFilter  # (it reads the batch: imported on demand)
            self._safety = SafetyFilter(self.config)
        stepping.rebuild(self._static, self._state)

    @property
    def difficulty(self) -> float:
        """Curriculum zeta in (0, 1] of the routes drawn from now on."""
        return self._difficulty

    @difficulty.setter
    def difficulty(self, value: float) -> None:
        if (isinstance(value, bool) or not isinstance(value, int | float | np.integer
                                                      | np.floating)
                or not (0.0 < value <= 1.0)):
            raise ValueError(f"difficulty must be in (0, 1], got {value!r}")
        if self._pool is not None and value != self._difficulty:
            self._pool = None          # routes drawn at the old difficulty are not used
        self._difficulty = value

    @property
    def rng(self) -> np.random.Generator:
        """The generator of routes, spawn points, obstacles and traffic (the state's)."""
        return self._state.rng

    @property
    def state(self) -> BatchState:
        """The state of every world (state.BatchState), the one ``stepping.step`` advances;
        the batch's own object, not a copy (``state.copy()`` gives one)."""
        return self._state

    @property
    def static(self) -> Static:
        """What the step reads and never writes (state.Static): the config, the motion
        backend, the current episodes' corridor table, shape features and paths."""
        return self._static

    @property
    def _backend(self):
        """The motion backend (KinematicBackend, PhysicsBackend or the weather's)."""
        return self._static.motion

    @property
    def _obstacles(self) -> ObstacleState | None:
        return self._state.obstacles

    # ------------------------------------------------------------------ read-only state
    @property
    def positions(self) -> np.ndarray:
        """(B, N, 3) world-frame positions."""
        return _read_only(self._state.positions)

    @property
    def velocities(self) -> np.ndarray:
        """(B, N, 3) world-frame velocities."""
        return _read_only(self._state.velocities)

    @property
    def attitudes(self) -> np.ndarray:
        """(B, N, 4) orientations of the UAVs as unit quaternions (w, x, y, z), body to
        world: a quadrotor's attitude in physics mode (level at spawn and once ended);
        the identity for point bodies, which never turn, and in kinematic mode."""
        if self.mode == "physics":
            return _read_only(self._static.motion.quaternions)
        level = np.zeros((self.num_worlds, self.num_uavs, 4))
        level[..., 0] = 1.0
        return _read_only(level)

    @property
    def status(self) -> np.ndarray:
        """(B, N) int8 codes of STATUS_NAMES: FLYING, ARRIVED, COLLIDED, BREACHED, TIMEOUT,
        OBSTACLE or WAITING."""
        return _read_only(self._state.status)

    @property
    def due_steps(self) -> np.ndarray:
        """(B, N) step at which each slot's current flight is scheduled to depart (all 0 for
        the paper's traffic: together, not continuous)."""
        if self._state.traffic is None:
            return _read_only(np.zeros_like(self._state.steps, shape=self._state.status.shape))
        return _read_only(self._state.traffic.due)

    @property
    def departure_steps(self) -> np.ndarray:
        """(B, N) step at which each slot's current flight departed, -1 while it waits."""
        if self._state.traffic is None:
            return _read_only(np.zeros_like(self._state.steps, shape=self._state.status.shape))
        return _read_only(self._state.traffic.departure)

    @property
    def corridor_index(self) -> np.ndarray:
        """(B, N) index of each UAV's current corridor in its world's route; on a network,
        its position on its own path (``current_corridor`` is the corridor's number)."""
        return _read_only(self._state.corridor_index)

    @property
    def current_corridor(self) -> np.ndarray:
        """(B, N) number of each UAV's current corridor in its world's corridor table (the
        corridor index on a route; on a network, the corridor of its own path it is in)."""
        return _read_only(stepping.current(self._static, self._state.corridor_index))

    @property
    def path_index(self) -> np.ndarray:
        """(B, N) each UAV's path, an index into ``network.paths`` (all 0 on a route)."""
        return _read_only(self._path_index)

    @property
    def origins(self) -> np.ndarray:
        """(B, N) each UAV's origin, an index into ``network.origins`` (all 0 on a route)."""
        return _read_only(self._origin)

    @property
    def destinations(self) -> np.ndarray:
        """(B, N) each UAV's destination, an index into ``network.destinations`` (all 0 on a
        route)."""
        return _read_only(self._destination)

    @property
    def own_paths(self) -> OwnPaths | None:
        """On a network, each UAV's corridor numbers (B, N, P), padded with the corridor
        count, and its path length (B, N); None on a route."""
        if self._static.own_paths is None:
            return None
        return OwnPaths(*(_read_only(a) for a in self._static.own_paths))

    @property
    def steps(self) -> np.ndarray:
        """(B,) env steps taken in each world's current episode."""
        return _read_only(self._state.steps)

    @property
    def flight_steps(self) -> np.ndarray:
        """(B, N) steps each UAV has flown this episode (its travel time once it arrived)."""
        return _read_only(self._state.flight_steps)

    @property
    def obstacle_positions(self) -> np.ndarray:
        """(B, M, 3) world-frame positions of the obstacles (M = 0 without obstacles)."""
        return _read_only(self._obstacle_array("positions"))

    @property
    def obstacle_velocities(self) -> np.ndarray:
        """(B, M, 3) world-frame velocities of the obstacles (static ones: zero)."""
        return _read_only(self._obstacle_array("velocities"))

    @property
    def obstacle_kinds(self) -> np.ndarray:
        """(M,) kind of each obstacle: an index into obstacles.OBSTACLE_KINDS (static,
        mobile); the static ones come first."""
        if self._state.obstacles is None:
            return _read_only(np.zeros(0, dtype=np.int64))
        return _read_only(self._state.obstacles.kinds)

    def _obstacle_array(self, name: str) -> np.ndarray:
        if self._state.obstacles is None:
            return np.zeros((self.num_worlds, 0, 3))
        return getattr(self._state.obstacles, name)

    @property
    def routes(self) -> tuple[Route, ...]:
        """One Route (corridor objects) per world, rebuilt from the packed arrays on demand;
        a batch on a network has none (ValueError: see ``networks``)."""
        if self._static.nets is not None:
            raise ValueError("a batch on a corridor network has no route per world: its "
                             "corridors are those of batch.networks")
        for b, route in enumerate(self._routes):
            if route is None:
                self._routes[b] = self._static.packed.route(b)
        return tuple(self._routes)

    @property
    def networks(self) -> tuple[Network, ...]:
        """The network of each world (all the same one on a fixed network; random networks
        are drawn anew at each reset); ValueError on a batch of routes."""
        if self._world_networks is None:
            raise ValueError("this batch flies routes, not corridor networks: see .routes")
        if self._obs is None:
            raise RuntimeError("call reset() first")
        return tuple(self._world_networks)

    @property
    def packed_routes(self) -> PackedRoutes:
        return self._static.packed

    # ------------------------------------------------------------------ reset
    def _spawn_radius(self) -> float:
        if self._random_networks is not None:
            return self.config.corridors.radius
        if self.network is not None:
            return min(self.network.disc_radius[d] for d in self.network.origins)
        return (self._fixed_route.corridors[0].radius if self._fixed_route is not None
                else self.config.corridors.radius)

    def _check_capacity(self) -> None:
        """All N spawn at once only in the paper's traffic; staggered departures wait for a
        clear point of the first layer, so any N fits. On a network the UAVs are shared out
        over its origins (the first take one more)."""
        if not self.config.traffic.staggered:
            origins = (len(self.network.origins) if self.network is not None
                       else self._random_networks.num_origins
                       if self._random_networks is not None else 1)
            check_capacity(-(-self.num_uavs // origins), self._spawn_radius(),
                           self.config.spawn)

    def reset(self, seed: int | None = None, worlds: np.ndarray | None = None
              ) -> tuple[dict[str, np.ndarray], dict]:
        """Start a new episode in every world, or only in `worlds` (distinct indices; the
        others go on, and the draws from the RNG are those of an auto-reset of the same
        worlds). seed: reseed the RNG first (routes are then drawn anew). Returns the
        observation dict of all worlds and info."""
        rows = np.arange(self.num_worlds) if worlds is None else np.asarray(worlds)
        if worlds is not None and self._obs is None:
            raise RuntimeError("call reset() for every world before resetting some")
        if (rows.ndim != 1 or not np.issubdtype(rows.dtype, np.integer)
                or (len(rows) and (rows.min() < 0 or rows.max() >= self.num_worlds))
                or len(np.unique(rows)) != len(rows)):
            raise ValueError(f"worlds must be distinct world indices in [0, "
                             f"{self.num_worlds}), got {np.asarray(worlds).tolist()!r}")
        if seed is not None:
            check_seed(seed, "CorridorBatch.reset")
            self._state.rng = np.random.default_rng(seed)
            if getattr(self._backend, "weather", None) is not None:
                self._backend.weather.reseed(seed)
            self._pool = None
        if len(rows):
            self._reset_worlds(rows)
            self._obs = stepping.observation(self._static, self._state)
        return self._obs.as_dict(), {"status": self.status}

    def _reset_worlds(self, worlds: np.ndarray) -> None:
        g, s = self._static, self._state
        if self._safety is not None:     # a new episode starts in the policies' hands
            self._safety.reset(worlds)
        if g.nets is not None:
            self._assign_paths(worlds)
        elif self._fixed_route is not None:
            g.packed.set_route(worlds, self._fixed_route)
        else:
            self._draw_routes(worlds)
        for b in worlds:
            self._routes[b] = self._fixed_route
        if g.nets is not None and s.traffic is None:
            s.positions[worlds] = self._network_spawn(worlds)
            s.status[worlds] = FLYING
        elif s.traffic is None:
            s.positions[worlds] = spawn_positions(
                g.packed.entry_center[worlds, 0], g.packed.entry_frame[worlds],
                float(g.packed.radius[worlds[0], 0]), self.num_uavs, self.config.spawn, s.rng)
            s.status[worlds] = FLYING
        else:               # every slot waits on its spawn point until its flight departs
            s.traffic.reset(worlds, s.rng, None if g.nets is None else self._origin[worlds])
            w, i = np.repeat(worlds, self.num_uavs), np.tile(np.arange(self.num_uavs),
                                                              len(worlds))
            s.positions[w, i] = s.traffic.spawn_points(w, i, *stepping.stream_discs(g))
            s.status[worlds] = WAITING
        s.velocities[worlds] = 0.0
        s.corridor_index[worlds] = 0
        s.steps[worlds] = 0
        s.flight_steps[worlds] = 0
        g.motion.reset_worlds(worlds, s.positions[worlds], s.velocities[worlds])
        if s.obstacles is not None and (self._fixed_route is not None
                                        or g.nets is not None):  # else pooled
            origins = (None if g.nets is None
                       else g.nets.origin_center[worlds, :g.nets.num_origins[worlds[0]]])
            draw_obstacles(s.obstacles, worlds, g.packed, s.rng, origins)
            if self._pinned is not None:
                self._pinned.pin(s.obstacles, worlds)
        g.features[worlds] = shape_features(g.packed.shape_table(worlds), self.config.observation)
        stepping.track(g, s, (worlds,))
        if s.traffic is not None:
            waiting = np.zeros(s.status.shape, dtype=bool)
            waiting[worlds] = True
            g.motion.park(waiting)
            stepping.depart(g, s, worlds)

    def _assign_paths(self, worlds: np.ndarray) -> None:
        """Each UAV of `worlds` an origin, destination and path of the network
        (networks.assign_paths, one draw per world) and its path's corridors; with random
        networks, each world's network is drawn first."""
        spec = self._random_networks
        for b in worlds:        # at reset only: a network and a permutation of UAVs per world
            if spec is not None:
                self._world_networks[b] = make_network(
                    spec.corridors, spec.merges, spec.splits, rng=self._state.rng,
                    difficulty=self.difficulty, test=bool(self.test),
                    sampling=self.config.corridors)
                self._static.nets.set_network(np.array([b]), self._world_networks[b])
            assignment = assign_paths(self._world_networks[b], self.num_uavs, self._state.rng)
            self._path_index[b] = assignment.path
            self._origin[b] = assignment.origin
            self._destination[b] = assignment.destination
        rows, index = worlds[:, None], self._path_index[worlds]
        self._static.own_paths.corridors[worlds] = self._static.nets.paths[rows, index]
        self._static.own_paths.length[worlds] = self._static.nets.path_length[rows, index]

    def _network_spawn(self, worlds: np.ndarray) -> np.ndarray:
        """(W, N, 3) start positions: the UAVs of origin o on the spawn grid of its disc
        (section 4), in UAV order; every world has the same count per origin."""
        positions = np.empty((len(worlds), self.num_uavs, 3))
        origin = self._origin[worlds]
        net = self._world_networks[worlds[0]]   # (origin radii are the same in all worlds)
        nets = self._static.nets
        for o, disc in enumerate(net.origins):
            w, i = np.nonzero(origin == o)
            if len(w):
                positions[w, i] = spawn_positions(
                    nets.origin_center[worlds, o], nets.origin_frame[worlds, o],
                    net.disc_radius[disc], len(w) // len(worlds), self.config.spawn,
                    self._state.rng).reshape(-1, 3)
        return positions

    def _draw_routes(self, worlds: np.ndarray) -> None:
        """New routes for `worlds`, taken from a pool drawn ROUTE_POOL at a time, with their
        obstacles (drawn for the whole pool at once, after its routes)."""
        count = len(worlds)
        if self._pool is None or self._pool_next + count > len(self._pool.kind):
            size = max(ROUTE_POOL, count)
            self._pool = PackedRoutes(size, self.num_corridors)
            self._pool.draw(np.arange(size), self.route_spec, rng=self._state.rng,
                            difficulty=self.difficulty, test=self.test,
                            sampling=self.config.corridors)
            self._pool_next = 0
            self._pool_obstacles = None
        if self._state.obstacles is not None and self._pool_obstacles is None:
            size = len(self._pool.kind)
            self._pool_obstacles = ObstacleState.empty(size, self.config.obstacles)
            draw_obstacles(self._pool_obstacles, np.arange(size), self._pool, self._state.rng)
        rows = np.arange(self._pool_next, self._pool_next + count)
        self._static.packed.copy_rows(self._pool, rows, worlds)
        if self._state.obstacles is not None:
            self._state.obstacles.copy_rows(self._pool_obstacles, rows, worlds)
        self._pool_next += count

    # ------------------------------------------------------------------ setting the state
    def set_state(self, positions: np.ndarray | None = None,
                  velocities: np.ndarray | None = None,
                  corridor_index: np.ndarray | None = None, status: np.ndarray | None = None,
                  worlds: np.ndarray | None = None,
                  obstacle_positions: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Overwrite the UAV state of some or all worlds; returns the new observation.

        worlds: distinct indices of the worlds to set (default: all B); each given array then
        has W = len(worlds) rows, in that order. positions, velocities: (W, N, 3) world frame,
        real and finite, coordinates within +-POSITION_BOUND, speeds at most SPEED_BOUND
        v_max (so every observation is finite). corridor_index: (W, N) integers in [0, K)
        (K corridors per route; on a network, positions on each UAV's own path, below its
        length). status: (W, N) integers, codes of STATUS_NAMES (under traffic WAITING stays
        the schedule's, and an ended flight does not fly again). obstacle_positions:
        (W, M, 3) world frame, finite, within +-POSITION_BOUND, for a batch with obstacles
        (a static obstacle's new home point; a mobile one heads from there to its
        waypoint). An argument left None keeps its current values. Everything is validated
        before anything is written: a bad argument raises a one-line ValueError naming it,
        and the batch is left unchanged.

        The routes, steps, flight_steps and the RNG are kept; the corridors and measures the
        next step and observation read are rebuilt from the new state, and so is the
        observation (``observation()`` returns it too). In physics mode the MuJoCo state of
        the set worlds restarts from the set positions and velocities (actuator filters idle)
        and UAVs that are not flying are parked, as after a step (their ``positions`` stay
        what was set). auto_reset resets a world only in the step that ends its last flying
        UAV, so a world set with no UAV flying stays as it is until ``reset()``.
        """
        if self._obs is None:
            raise RuntimeError("call reset() before set_state()")
        b, n, k = self.num_worlds, self.num_uavs, self.num_corridors
        if worlds is None:
            rows = np.arange(b)
        else:
            rows = np.asarray(worlds)
            if (rows.ndim != 1 or not len(rows) or not np.issubdtype(rows.dtype, np.integer)
                    or rows.min() < 0 or rows.max() >= b or len(np.unique(rows)) != len(rows)):
                raise ValueError(f"worlds must be distinct world indices in [0, {b}), "
                                 f"got {np.asarray(worlds).tolist()!r}")
        w = len(rows)
        new: dict[str, np.ndarray] = {}
        m = 0 if self._state.obstacles is None else self._state.obstacles.num_obstacles
        if obstacle_positions is not None and not m:
            raise ValueError("obstacle_positions given, but the batch has no obstacles "
                             "(EnvConfig.obstacles)")
        for name, value, shape in (("positions", positions, (w, n, 3)),
                                   ("velocities", velocities, (w, n, 3)),
                                   ("obstacle_positions", obstacle_positions, (w, m, 3))):
            if value is None:
                continue
            try:
                array = np.array(value)
            except (TypeError, ValueError):
                raise ValueError(f"{name} must be a numeric array of shape {shape}") from None
            if array.dtype.kind not in "fiu":
                raise ValueError(f"{name} must be a real numeric array of shape {shape}, got "
                                 f"dtype {array.dtype}")
            array = array.astype(np.float64)
            if array.shape != shape:
                raise ValueError(f"{name} must have shape {shape}, got {array.shape}")
            _check_finite(name, array, rows,
                          "obstacle" if name == "obstacle_positions" else "uav",
                          np.inf if name == "velocities" else POSITION_BOUND)
            new[name] = array
        if "velocities" in new:
            _check_speeds("velocities", new["velocities"], rows,
                          SPEED_BOUND * self.config.limits.v_max)
        for name, value, high, what in (
                ("corridor_index", corridor_index, k, f"corridor indices in [0, {k})"),
                ("status", status, len(STATUS_NAMES),
                 f"status codes in [0, {len(STATUS_NAMES)}) (STATUS_NAMES)")):
            if value is None:
                continue
            array = np.array(value)
            if array.shape != (w, n):
                raise ValueError(f"{name} must have shape {(w, n)}, got {array.shape}")
            if not np.issubdtype(array.dtype, np.integer):
                raise ValueError(f"{name} must hold integers ({what}), got dtype {array.dtype}")
            _check_codes(name, array, rows, high, what)
            new[name] = array
        if "corridor_index" in new and self._static.own_paths is not None:
            _check_on_path("corridor_index", new["corridor_index"],
                           self._static.own_paths.length[rows], rows)
        if "status" in new:
            was, now = self._state.status[rows] == WAITING, new["status"] == WAITING
            if (was != now).any():
                r, i = map(int, np.argwhere(was != now)[0])
                raise ValueError(f"status WAITING is the traffic schedule's: uav_{i} in world "
                                 f"{int(rows[r])} {'waits' if was[r, i] else 'does not wait'}"
                                 f" and must keep doing so")
            revived = (self._state.traffic is not None) & (self._state.status[rows] != FLYING) & (
                new["status"] == FLYING)
            if revived.any():
                r, i = map(int, np.argwhere(revived)[0])
                ended = STATUS_NAMES[self._state.status[rows[r], i]]
                raise ValueError(f"status FLYING for uav_{i} in world {int(rows[r])}, whose "
                                 f"flight ended ({ended}): "
                                 f"under traffic a slot flies again only as the schedule's "
                                 f"next flight")
        g, s = self._static, self._state
        for name in ("positions", "velocities", "corridor_index", "status"):
            if name in new:              # the arguments are the state's fields
                getattr(s, name)[rows] = new[name]
        if "obstacle_positions" in new:
            place(s.obstacles, rows, new["obstacle_positions"])
        g.motion.reset_worlds(rows, s.positions[rows], s.velocities[rows])
        ended = np.zeros((b, n), dtype=bool)
        ended[rows] = s.status[rows] != FLYING
        g.motion.park(ended)
        stepping.track(g, s, (rows,))
        self._obs = stepping.observation(g, s)
        return self.observation()

    # ------------------------------------------------------------------ step
    def check_actions(self, actions: np.ndarray) -> np.ndarray:
        """Validate (B, N, 3) actions of the flying UAVs; raise ValueError naming the UAV
        (TypeError unless they are real numbers: complex, boolean, text or object arrays
        are refused, not cast). Returns them as float64."""
        array = np.asarray(actions)
        if array.dtype.kind not in "fiu":
            raise TypeError(f"actions must be real numbers (a float or integer array), got "
                            f"dtype {array.dtype}")
        actions = array.astype(np.float64, copy=False)
        expected = (self.num_worlds, self.num_uavs, 3)
        if actions.shape != expected:
            raise ValueError(f"actions must have shape {expected}, got {actions.shape}")
        if actions.min() >= 0.0 and actions.max() <= 1.0:    # NaN fails both
            return actions
        flying = self._state.status == FLYING
        # NaN fails both comparisons, so it is caught here too
        bad = flying & ~np.all((actions >= 0.0) & (actions <= 1.0), axis=-1)
        if bad.any():
            w, i = map(int, np.argwhere(bad)[0])
            problem = "is not finite" if not np.all(np.isfinite(actions[w, i])) else (
                "is outside [0, 1]")
            raise ValueError(f"action of uav_{i} in world {w} {problem}: {actions[w, i].tolist()}")
        return actions

    def step(self, actions: np.ndarray):
        """Advance every world one env step.

        actions: (B, N, 3) in [0, 1]; rows of UAVs that are not flying are ignored.
        Returns (obs, rewards (B, N), terminations (B, N), truncations (B, N), info) where
        info holds "reward_terms", "status", "active" (UAVs that flew this step) and
        "done_worlds" (B,); with auto_reset and some world done, "final_observation",
        "final_status" and "final_flight_steps" hold the last state of the done worlds
        (rows in the order of np.flatnonzero(done_worlds)), which were then reset.
        With traffic (config.traffic other than together without continuous flow),
        "flights" holds the traffic.FlightRecords of the flights that ended in this step,
        and "status" the slots after the step's queueing and departures (docs/design.md
        section 14); terminations and truncations are per flight. With a safety filter
        (config.safety, docs/safety.md) the actions flown are its safe ones, and
        "safety" holds, per UAV (B, N), what it did: "changed", "correction",
        "infeasible", "recovering" (safety.SafetyResult).
        """
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        actions = self.check_actions(actions)
        safety = None
        if self._safety is not None:     # the filtered actions are the ones flown
            safety = self._safety(self, actions)
            actions = safety.actions
        static, state = self._static, self._state
        out = stepping.step(static, state, actions)
        info = {"reward_terms": out.terms, "status": self.status.copy(), "active": out.active,
                "done_worlds": out.done}
        if safety is not None:
            info["safety"] = {k: getattr(safety, k) for k in SAFETY_INFO}
        if out.flights is not None:
            info["flights"] = out.flights
        own, done = out.own, out.done
        if self.auto_reset and done.any():
            worlds = np.flatnonzero(done)
            # no UAV of a done world flies, so all its tokens are padding
            tokens, mask = no_tokens(len(worlds), self.num_uavs, self.config.observation)
            info["final_observation"] = Observation(own[worlds], tokens, mask).as_dict()
            info["final_status"] = state.status[worlds]
            info["final_flight_steps"] = state.flight_steps[worlds]
            self._reset_worlds(worlds)
            own[worlds] = stepping.own_states(static, state, worlds)
        self._obs = stepping.observation(static, state, own)
        return self._obs.as_dict(), out.rewards, out.terminated, out.truncated, info

    def observation(self) -> dict[str, np.ndarray]:
        """The current observation (copies)."""
        if self._obs is None:
            raise RuntimeError("call reset() first")
        return {k: v.copy() for k, v in self._obs.as_dict().items()}

    # ------------------------------------------------------------------ saving
    STATE_VERSION = 1

    def state_dict(self) -> dict:
        """The batch's episode state as arrays and plain values (what a training checkpoint
        stores; inverse: ``load_state_dict``). Kinematic mode only: MuJoCo's state is not
        part of it, so a physics-mode batch raises ValueError (its episodes restart)."""
        if self.mode != "kinematic":
            raise ValueError("only a kinematic-mode batch can save its episode state")
        if self._obs is None:
            raise ValueError("call reset() before state_dict()")
        return {"version": self.STATE_VERSION, "num_worlds": self.num_worlds,
                "num_uavs": self.num_uavs, "num_corridors": self.num_corridors,
                **{name: getattr(self._state, name).copy() for name in SAVED},
                "routes": {k: v.copy() for k, v in self._static.packed.arrays().items()},
                "pool": None if self._pool is None else self._pool.arrays(),
                "pool_next": self._pool_next, "difficulty": self._difficulty,
                "rng": self._state.rng.bit_generator.state,
                "obstacles": None if self._state.obstacles is None else {
                    name: getattr(self._state.obstacles, name).copy() for name in OBSTACLE_ARRAYS},
                "pool_obstacles": None if self._pool_obstacles is None else {
                    name: getattr(self._pool_obstacles, name).copy()
                    for name in OBSTACLE_ARRAYS},
                "traffic": None if self._state.traffic is None else self._state.traffic.arrays(),
                "weather": (None if getattr(self._backend, "weather", None) is None
                            else self._backend.weather.state_dict()),
                "paths": None if self._static.own_paths is None else {
                    "path_index": self._path_index.copy(), "origin": self._origin.copy(),
                    "destination": self._destination.copy(),
                    "corridors": self._static.own_paths.corridors.copy(),
                    "length": self._static.own_paths.length.copy(),
                    "graphs": None if self._random_networks is None else [
                        graph_arrays(net) for net in self._world_networks]}}

    _REQUIRED = ("version", "num_worlds", "num_uavs", "num_corridors",
                 *SAVED, "routes", "pool", "pool_next", "difficulty",
                 "rng")
    """The keys of every saved state (obstacles, pool_obstacles, traffic and paths may be
    absent: states saved before they existed)."""

    def load_state_dict(self, state: dict) -> None:
        """Continue the episodes saved by ``state_dict``.

        Everything is checked before anything is written: a state of another mode, size,
        route length, network or traffic, a missing key, an array of another shape or type,
        or a value that no episode has (what ``set_state`` refuses, corridors that are not
        corridors (``_checked_routes``), obstacles, paths, traffic and RNG states that no
        batch saves) is one ValueError naming it, and nothing changes."""
        self._write_state(self._checked_state(state))

    def _checked_state(self, state) -> dict:
        """The validated copies load_state_dict writes, by name: fields of the state
        (state.BatchState) and of the static (state.Static), else the batch's attributes."""
        if self.mode != "kinematic":
            raise ValueError("only a kinematic-mode batch can load an episode state")
        if not isinstance(state, dict):
            raise ValueError(f"a batch state is a dict (from state_dict), got "
                             f"{type(state).__name__}")
        if state.get("version") != self.STATE_VERSION:
            raise ValueError(f"batch state version {state.get('version')!r} is not "
                             f"{self.STATE_VERSION}")
        missing = [key for key in self._REQUIRED if key not in state]
        if missing:
            raise ValueError(f"saved batch misses the key {missing[0]!r}")
        for name in ("num_worlds", "num_uavs", "num_corridors"):
            value = state[name]
            if (isinstance(value, bool) or not isinstance(value, int | np.integer)
                    or value != getattr(self, name)):
                raise ValueError(f"saved batch has {name}={value!r}, this batch "
                                 f"{getattr(self, name)}")
        b, k = self.num_worlds, self.num_corridors
        new = {name: _saved_array(state, name, getattr(self._state, name).shape,
                                  getattr(self._state, name).dtype,
                                  name not in ("positions", "velocities"))
               for name in SAVED}
        every = np.arange(b)      # the same value checks as set_state's
        _check_finite("saved batch positions", new["positions"], every)
        _check_finite("saved batch velocities", new["velocities"], every, bound=np.inf)
        _check_speeds("saved batch velocities", new["velocities"], every,
                      SPEED_BOUND * self.config.limits.v_max)
        _check_codes("saved batch corridor_index", new["corridor_index"], every, k,
                     f"corridor indices in [0, {k})")
        _check_codes("saved batch status", new["status"], every, len(STATUS_NAMES),
                     f"status codes in [0, {len(STATUS_NAMES)}) (STATUS_NAMES)")
        if self._state.traffic is None and (new["status"] == WAITING).any():
            raise ValueError("saved batch status has WAITING slots, but this batch has no "
                             "traffic (EnvConfig.traffic)")
        for name in ("steps", "flight_steps"):
            if (new[name] < 0).any():
                raise ValueError(f"saved batch {name} must be >= 0")
        new["packed"] = _checked_routes("saved batch routes", state["routes"], b, k)
        new["_pool"] = (None if state["pool"] is None
                        else _checked_routes("saved batch pool", state["pool"], None, k))
        size = 0 if new["_pool"] is None else len(new["_pool"].kind)
        pool_next = state["pool_next"]
        if (isinstance(pool_next, bool) or not isinstance(pool_next, int | np.integer)
                or pool_next < 0 or (new["_pool"] is not None and pool_next > size)):
            raise ValueError(f"saved batch pool_next must be an integer in [0, {size}] (the "
                             f"routes of its pool), got {pool_next!r}")
        new["_pool_next"] = int(pool_next)
        difficulty = state["difficulty"]
        if (isinstance(difficulty, bool)
                or not isinstance(difficulty, int | float | np.integer | np.floating)
                or not 0.0 < difficulty <= 1.0):
            raise ValueError(f"saved batch difficulty must be in (0, 1], got {difficulty!r}")
        new["_difficulty"] = float(difficulty)
        new["rng"] = np.random.default_rng()
        try:
            new["rng"].bit_generator.state = state["rng"]
        except (TypeError, ValueError, KeyError, OverflowError):
            raise ValueError("saved batch rng is not the state of a numpy PCG64 generator "
                             "(rng.bit_generator.state)") from None
        new.update(self._checked_obstacles(state, size))
        new.update(self._checked_paths(state.get("paths"), new))
        traffic = state.get("traffic")
        if (traffic is None) != (self._state.traffic is None):
            raise ValueError("saved batch and this batch differ in having traffic "
                             "(EnvConfig.traffic)")
        if traffic is not None:
            new["traffic"] = self._state.traffic.check(
                traffic, new["status"], None if self._static.nets is None else new["_origin"])
        weather = getattr(self._backend, "weather", None)
        saved = state.get("weather")      # absent, None: saved before it was held
        if saved is not None and weather is None:
            raise ValueError("saved batch has a weather state, this batch a calm "
                             "EnvConfig.weather")
        if saved is not None:
            new["weather"] = weather.checked_state(saved)
        return new

    def _checked_obstacles(self, state: dict, pool_size: int) -> dict:
        saved = state.get("obstacles")
        if (saved is None) != (self._state.obstacles is None):
            raise ValueError("saved batch and this batch differ in having obstacles")
        if saved is None:
            return {}
        cfg, k = self.config.obstacles, self.num_corridors
        bounds = (POSITION_BOUND, SPEED_BOUND * max(self.config.limits.v_max, cfg.speed_max))
        out = {"obstacles": checked_state(saved, cfg, self.num_worlds, k, *bounds,
                                           "saved batch obstacles"),
               "_pool_obstacles": None}
        pool = state.get("pool_obstacles")
        if pool is not None and pool_size:
            out["_pool_obstacles"] = checked_state(pool, cfg, pool_size, k, *bounds,
                                                   "saved batch pool_obstacles")
        return out

    def _checked_paths(self, paths, new: dict) -> dict:
        """The saved paths (and, with random networks, each world's network rebuilt from its
        saved graph over the saved corridor table), checked against the networks."""
        if (paths is None) != (self._static.own_paths is None):
            raise ValueError("saved batch and this batch differ in flying a corridor network")
        if paths is None:
            return {}
        if not isinstance(paths, dict):
            raise ValueError(f"saved batch paths must be a dict, got {type(paths).__name__}")
        b, n = self.num_worlds, self.num_uavs
        shapes = {"path_index": (b, n), "origin": (b, n), "destination": (b, n),
                  "corridors": self._static.own_paths.corridors.shape, "length": (b, n)}
        missing = [key for key in shapes if key not in paths]
        if missing:
            raise ValueError(f"saved batch paths miss the array {missing[0]!r}")
        out = {key: _saved_array(paths, key, shape, np.int64, True)
               for key, shape in shapes.items()}
        nets, networks = self._static.nets, self._world_networks
        if self._random_networks is not None:
            nets, networks = self._checked_graphs(paths.get("graphs"), new["packed"])
        index = out["path_index"]
        rows = np.arange(b)[:, None]
        if ((index < 0) | (index >= nets.num_paths[:, None])).any():
            w, i = map(int, np.argwhere((index < 0) | (index >= nets.num_paths[:, None]))[0])
            raise ValueError(f"saved batch paths path_index of uav_{i} in world {w} must be "
                             f"a path of its network, got {int(index[w, i])}")
        expected = {"corridors": nets.paths[rows, index],
                    "length": nets.path_length[rows, index],
                    "origin": nets.path_origin[rows, index],
                    "destination": nets.path_destination[rows, index]}
        for key, value in expected.items():
            bad = (out[key] != value).reshape(b, n, -1).any(axis=-1)
            if bad.any():
                w, i = map(int, np.argwhere(bad)[0])
                raise ValueError(f"saved batch paths {key} of uav_{i} in world {w} is not "
                                 f"that of its path {int(index[w, i])}")
        _check_on_path("saved batch corridor_index", new["corridor_index"], out["length"],
                       np.arange(b))
        return {"_path_index": index, "_origin": out["origin"],
                "_destination": out["destination"],
                "own_paths": OwnPaths(out["corridors"], out["length"]),
                "nets": nets, "_world_networks": networks}

    def _checked_graphs(self, graphs, packed: PackedRoutes
                        ) -> tuple[PackedNetworks, list[Network]]:
        """Random networks: each world's Network from its saved graph and the saved corridor
        table, packed (the table itself kept as saved, bit for bit)."""
        b, spec = self.num_worlds, self._random_networks
        if not isinstance(graphs, list | tuple) or len(graphs) != b:
            raise ValueError(f"saved batch paths graphs must be a list of {b} network graphs "
                             f"(networks.graph_arrays)")
        q, p = self._static.nets.paths.shape[1:]
        nets = PackedNetworks(b, spec.corridors, q, p, spec.num_origins)
        networks = []
        for w, graph in enumerate(graphs):
            try:
                if len(graph["entry_disc"]) != spec.corridors:
                    raise ValueError(f"it has {len(graph['entry_disc'])} corridors, not "
                                     f"{spec.corridors}")
                net = from_graph_arrays(packed, w, graph)
                if len(net.origins) != spec.num_origins:
                    raise ValueError(f"it has {len(net.origins)} origins, not "
                                     f"{spec.num_origins}")
                nets.set_network(np.array([w]), net)
            except (KeyError, TypeError, IndexError, AttributeError, ValueError) as err:
                reason = str(err).splitlines()[0] if str(err) else type(err).__name__
                raise ValueError(f"saved batch paths graphs[{w}] is not a network of this "
                                 f"batch: {reason}") from None
            networks.append(net)
        nets.corridors.copy_rows(packed, np.arange(b), np.arange(b))
        return nets, networks

    def _write_state(self, new: dict) -> None:
        """Write what _checked_state returned (nothing here can fail)."""
        traffic = new.pop("traffic", None)
        weather = new.pop("weather", None)
        if weather is not None:
            self._backend.weather.write_state(weather)
        if self._static.nets is not None and self._random_networks is None:
            self._static.nets.corridors.copy_rows(new["packed"], np.arange(self.num_worlds),
                                                  np.arange(self.num_worlds))
            new["packed"] = self._static.nets.corridors   # the table later resets write to
        elif self._static.nets is not None:
            new["packed"] = new["nets"].corridors
        for name, value in new.items():   # the state's fields, the static's, the batch's
            setattr(self._state if name in _STATE_FIELDS else self._static
                    if name in _STATIC_FIELDS else self, name, value)
        if traffic is not None:
            self._state.traffic.load(traffic)
        self._routes = [self._fixed_route] * self.num_worlds
        stepping.rebuild(self._static, self._state)
        self._obs = stepping.observation(self._static, self._state)
