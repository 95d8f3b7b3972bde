"""The state of a CorridorBatch as arrays, and what its step reads but never writes.

``BatchState`` holds everything a step reads and writes (docs/design.md section 16): the
UAVs' positions, velocities, statuses, corridor indices, step counters, the caches of each
UAV's current corridor and its measure, the obstacles, the traffic schedule and the RNG.
``Static`` holds what the step only reads: the config, the motion backend, the corridor
table of the current episodes (``PackedRoutes``), their shape features and, on a network,
each UAV's own path, and the compiled kernels' fixed arguments. Resets rewrite both (new
routes, new paths); a step writes only the ``BatchState`` it is given.

The functions of ``mjcorridor.stepping`` take ``(static, state)``; ``CorridorBatch`` holds
one of each and is the stateful shell over them.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np

from .config import EnvConfig
from .events import OwnPaths
from .kernels import turns_like_matmul
from .networks import PackedNetworks
from .observations import token_dim
from .obstacles import OBSTACLE_ARRAYS, ObstacleState
from .rewards import TERMS
from .routes import Local, Measure, PackedRoutes
from .traffic import Traffic

SAVED = ("positions", "velocities", "status", "corridor_index", "steps", "flight_steps")
"""The per-UAV and per-world arrays of ``BatchState`` that ``CorridorBatch.state_dict``
saves under these names."""


@dataclass(eq=False)
class BatchState:
    """What a step of B worlds x N UAVs reads and writes.

    positions, velocities: (B, N, 3) float64, world frame. status: (B, N) int8 codes of
    names.STATUS_NAMES. corridor_index: (B, N) int64, the corridor of the route (on a
    network, the position on the UAV's own path). steps: (B,) int64 env steps of each
    world's episode. flight_steps: (B, N) int64 steps each UAV has flown. local: the
    gathered current corridor of every UAV (routes.Local, (B, N, ...) arrays) and where:
    the measure of its position in it (routes.Measure), both caches that every step and
    observation read and that the step and resets keep up to date. obstacles: their
    positions, velocities and waypoints (None without obstacles). traffic: the departure
    schedule's arrays (traffic.Traffic; None for the paper's traffic). rng: the generator
    of the mobile obstacles' waypoints, the Poisson schedule and the resets.

    The step replaces some arrays by new ones (numpy's np.where, the compiled kernel's
    outputs) and writes others in place, so a state is not shared between batches; copy()
    gives an independent one.
    """

    positions: np.ndarray
    velocities: np.ndarray
    status: np.ndarray
    corridor_index: np.ndarray
    steps: np.ndarray
    flight_steps: np.ndarray
    local: Local
    where: Measure
    rng: np.random.Generator
    obstacles: ObstacleState | None = None
    traffic: Traffic | None = None

    @classmethod
    def zeros(cls, num_worlds: int, num_uavs: int, rng: np.random.Generator,
              obstacles: ObstacleState | None = None, traffic: Traffic | None = None
              ) -> BatchState:
        """A state of B x N UAVs at the origin, FLYING (0) in corridor 0, with empty caches
        (a batch's reset fills them)."""
        b, n = num_worlds, num_uavs
        return cls(np.zeros((b, n, 3)), np.zeros((b, n, 3)), np.zeros((b, n), dtype=np.int8),
                   np.zeros((b, n), dtype=np.int64), np.zeros(b, dtype=np.int64),
                   np.zeros((b, n), dtype=np.int64), None, None, rng, obstacles, traffic)

    def copy(self) -> BatchState:
        """An independent deep copy (arrays, caches, obstacles, traffic, RNG state)."""
        rng = np.random.default_rng()
        rng.bit_generator.state = self.rng.bit_generator.state
        obstacles = None if self.obstacles is None else replace(
            self.obstacles, **{name: getattr(self.obstacles, name).copy()
                               for name in OBSTACLE_ARRAYS})
        return BatchState(*(getattr(self, name).copy() for name in SAVED),
                          Local(*(a.copy() for a in self.local)),
                          Measure(*(a.copy() for a in self.where)), rng, obstacles,
                          None if self.traffic is None else self.traffic.copy())


class KernelConstants(NamedTuple):
    """The fixed arguments of kernels.kinematic_step and kernels.own_state (backend "numba",
    kinematic mode): empty obstacle and path arrays, each UAV's last corridor on a route,
    the obstacle reach (d_safe + obstacle radius), the limits (a_max, dt, v_max, d_safe) and
    the reward coefficients in TERMS order, the terms whose coefficient is an int (numpy
    then gives an integer term), the episode limit t_max, the observation's lookahead and
    1 / position_scale; for the tokens: whether kernels.observe makes them
    (kernels.turns_like_matmul), the UAV neighbours per observer, 1 / sensing radius and the
    token width."""

    no_obstacles: np.ndarray
    no_paths: np.ndarray
    last: np.ndarray
    obstacle_reach: float
    limits: np.ndarray
    rewards: np.ndarray
    integer_terms: tuple[str, ...]
    t_max: int
    lookahead: bool
    inv_position: float
    observe: bool
    neighbours: int
    inv_range: float
    token_width: int

    @classmethod
    def of(cls, config: EnvConfig, num_worlds: int, num_uavs: int, num_corridors: int
           ) -> KernelConstants:
        b, n, limits, obs = num_worlds, num_uavs, config.limits, config.observation
        m = min(n - 1, obs.max_neighbors)
        return cls(np.zeros((b, 0, 3)), np.zeros((b, n, 0), dtype=np.int64),
                   np.full((b, n), num_corridors - 1, dtype=np.int64),
                   limits.d_safe + config.obstacles.radius,
                   np.array([limits.a_max, limits.dt, limits.v_max, limits.d_safe], dtype=float),
                   np.array([getattr(config.rewards, name) for name in TERMS], dtype=float),
                   tuple(name for name in TERMS
                         if isinstance(getattr(config.rewards, name), int)),
                   int(limits.t_max), bool(obs.lookahead), 1.0 / obs.position_scale,
                   turns_like_matmul(m), m, 1.0 / obs.sensing_radius, token_dim(obs))


@dataclass(eq=False)
class Static:
    """What a step reads and never writes (resets rewrite the episode's geometry).

    config: the batch's EnvConfig. backend: "numpy" or "numba". mode: "kinematic" or
    "physics". motion: the backend that
    moves the UAVs (kinematics.KinematicBackend, which holds no state; physics mode's
    PhysicsBackend and the weather's hold their own: MuJoCo's data, the wind fields).
    num_corridors: K, the corridors of a route (of the corridor table on a network).
    packed: the corridor table of the worlds' current episodes (B, K). features: their
    shape features (observations.shape_features). nets: the packed networks (None on
    routes); own_paths: each UAV's path on a network (None on routes). kernel: the compiled
    step's fixed arguments where the compiled kinematic step runs (None: the numpy step).
    """

    config: EnvConfig
    backend: str
    mode: str
    motion: object
    num_corridors: int
    packed: PackedRoutes
    features: np.ndarray | None = None
    nets: PackedNetworks | None = None
    own_paths: OwnPaths | None = None
    kernel: KernelConstants | None = None
    packed_cache: tuple = field(default=(None, ()), repr=False)

    @property
    def compiled(self) -> bool:
        """Whether the compiled kinematic step (kernels.kinematic_step) runs."""
        return self.kernel is not None

    def packed_arrays(self) -> tuple[np.ndarray, ...]:
        """The corridor table's arrays in routes.Local's order, as the kernels take them
        (kept while the table is the same object: its arrays are written in place)."""
        if self.packed_cache[0] is not self.packed:
            self.packed_cache = (self.packed,
                                 tuple(getattr(self.packed, f) for f in Local._fields))
        return self.packed_cache[1]
