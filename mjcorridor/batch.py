"""CorridorBatch: B worlds of N UAVs on arrays, stepped by the kinematic or physics backend.

This is the simulator core; ``env.CorridorParallelEnv`` is a thin named view over it with
B = 1, and the trainer and evaluator use it directly. State arrays are exposed read-only.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .config import MODES, EnvConfig
from .events import detect
from .geometry import frame_from_axis
from .kinematics import KinematicBackend, action_to_acceleration
from .observations import Observation, observe
from .rewards import TERMS, reward_terms
from .routes import PackedRoutes, Route, make_route, measure, parse_spec

FLYING, ARRIVED, COLLIDED, BREACHED, TIMEOUT = range(5)
STATUS_NAMES = ("flying", "arrived", "collided", "breached", "timeout")


def spawn_offsets(radius: float, cfg) -> np.ndarray:
    """Hexagonal grid points (M, 2) of pitch cfg.spacing within radius - cfg.margin."""
    reach = radius - cfg.margin
    if reach < 0:
        raise ValueError(f"corridor radius {radius:g} leaves no room for spawning "
                         f"(SpawnConfig.margin={cfg.margin:g})")
    rows = int(math.ceil(reach / (cfg.spacing * math.sqrt(3) / 2))) + 1
    pts = [((i + 0.5 * (j % 2)) * cfg.spacing, j * cfg.spacing * math.sqrt(3) / 2)
           for j in range(-rows, rows + 1) for i in range(-rows - 1, rows + 2)]
    pts = np.array([p for p in pts if math.hypot(*p) <= reach + 1e-9])
    return pts[np.argsort(np.hypot(pts[:, 0], pts[:, 1]), kind="stable")]


def _read_only(a: np.ndarray) -> np.ndarray:
    view = a.view()
    view.flags.writeable = False
    return view


class CorridorBatch:
    """B independent worlds with N UAVs each.

    route: letters (``"cttc"``), a corridor count (random types per episode) or a Route.
    scene: an MJCF scene file written by ``mjcorridor.scene``; its route is used in every world.
    mode: "kinematic" or "physics". test: the paper's test-mode routes.
    difficulty: curriculum zeta in (0, 1] for newly drawn routes (settable between episodes).
    auto_reset: worlds whose UAVs have all ended are reset inside ``step``; their last
      observation is kept in ``info["final_observation"]``.
    """

    def __init__(self, num_worlds: int = 1, num_uavs: int = 5, route: str | int | Route = "cttc",
                 mode: str = "kinematic", seed: int | None = None, config: EnvConfig | None = None,
                 test: bool = False, difficulty: float = 1.0, auto_reset: bool = False,
                 scene: str | Path | None = None):
        if not isinstance(num_worlds, int | np.integer) or num_worlds < 1:
            raise ValueError(f"num_worlds must be a positive integer, got {num_worlds!r}")
        if not isinstance(num_uavs, int | np.integer) or num_uavs < 1:
            raise ValueError(f"num_uavs must be a positive integer, got {num_uavs!r}")
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        self.config = config or EnvConfig()
        if scene is not None:
            from .scene import load_route
            route = load_route(scene)
        self.route_spec = route
        self._fixed_route = route if isinstance(route, Route) else None
        self.num_corridors = (len(route) if self._fixed_route is not None
                              else len(parse_spec(route, np.random.default_rng(0))))
        if not (0.0 < difficulty <= 1.0):
            raise ValueError(f"difficulty must be in (0, 1], got {difficulty!r}")
        self.num_worlds, self.num_uavs, self.mode = int(num_worlds), int(num_uavs), mode
        self.test, self.difficulty, self.auto_reset = test, difficulty, auto_reset
        self._check_capacity()
        b, n = self.num_worlds, self.num_uavs
        self._packed = PackedRoutes(b, self.num_corridors)
        self._routes: list[Route] = [None] * b  # type: ignore[list-item]
        self._pos = np.zeros((b, n, 3))
        self._vel = np.zeros((b, n, 3))
        self._status = np.zeros((b, n), dtype=np.int8)
        self._index = np.zeros((b, n), dtype=np.int64)
        self._steps = np.zeros(b, dtype=np.int64)
        self._flight = np.zeros((b, n), dtype=np.int64)
        if mode == "physics":
            from .physics import PhysicsBackend
            self._backend = PhysicsBackend(b, n, self.config)
        else:
            self._backend = KinematicBackend(self.config.limits)
        self.rng = np.random.default_rng(seed)
        self._obs: Observation | None = None

    # ------------------------------------------------------------------ read-only state
    @property
    def positions(self) -> np.ndarray:
        """(B, N, 3) world-frame positions."""
        return _read_only(self._pos)

    @property
    def velocities(self) -> np.ndarray:
        """(B, N, 3) world-frame velocities."""
        return _read_only(self._vel)

    @property
    def status(self) -> np.ndarray:
        """(B, N) int8: FLYING, ARRIVED, COLLIDED, BREACHED or TIMEOUT."""
        return _read_only(self._status)

    @property
    def corridor_index(self) -> np.ndarray:
        """(B, N) index of each UAV's current corridor in its world's route."""
        return _read_only(self._index)

    @property
    def steps(self) -> np.ndarray:
        """(B,) env steps taken in each world's current episode."""
        return _read_only(self._steps)

    @property
    def flight_steps(self) -> np.ndarray:
        """(B, N) steps each UAV has flown this episode (its travel time once it arrived)."""
        return _read_only(self._flight)

    @property
    def routes(self) -> tuple[Route, ...]:
        return tuple(self._routes)

    @property
    def packed_routes(self) -> PackedRoutes:
        return self._packed

    # ------------------------------------------------------------------ reset
    def _check_capacity(self) -> None:
        radius = (self._fixed_route.corridors[0].radius if self._fixed_route is not None
                  else self.config.corridors.radius)
        per_layer = len(spawn_offsets(radius, self.config.spawn))
        capacity = per_layer * self.config.spawn.max_layers
        if self.num_uavs > capacity:
            raise ValueError(
                f"num_uavs={self.num_uavs} does not fit on the entry disc: at most {capacity} "
                f"UAVs ({per_layer} per layer x {self.config.spawn.max_layers} layers, spacing "
                f"{self.config.spawn.spacing:g})")

    def reset(self, seed: int | None = None) -> tuple[dict[str, np.ndarray], dict]:
        """Start a new episode in every world. Returns (observation dict, info)."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self._reset_worlds(np.arange(self.num_worlds))
        self._obs = self._observe()
        return self._obs.as_dict(), {"status": self.status}

    def _reset_worlds(self, worlds: np.ndarray) -> None:
        spawn = self.config.spawn
        for b in worlds:
            route = self._fixed_route or make_route(
                self.route_spec, rng=self.rng, difficulty=self.difficulty, test=self.test,
                sampling=self.config.corridors)
            self._routes[b] = route
            self._packed.set_world(int(b), route)
            first = route.corridors[0]
            offsets = spawn_offsets(first.radius, spawn)
            layer = np.arange(self.num_uavs) // len(offsets)
            slots = np.concatenate([self.rng.permutation(len(offsets))
                                    for _ in range(layer[-1] + 1)])[:self.num_uavs]
            e_x, e_y, normal = frame_from_axis(first.entry_normal)
            depth = spawn.depth + layer * spawn.layer_gap
            self._pos[b] = (first.entry_center + depth[:, None] * normal
                            + offsets[slots, :1] * e_x + offsets[slots, 1:] * e_y)
        self._vel[worlds] = 0.0
        self._status[worlds] = FLYING
        self._index[worlds] = 0
        self._steps[worlds] = 0
        self._flight[worlds] = 0
        self._backend.reset_worlds(worlds, self._pos[worlds], self._vel[worlds])

    # ------------------------------------------------------------------ step
    def check_actions(self, actions: np.ndarray) -> np.ndarray:
        """Validate (B, N, 3) actions of the flying UAVs; raise ValueError naming the UAV."""
        actions = np.asarray(actions, dtype=np.float64)
        expected = (self.num_worlds, self.num_uavs, 3)
        if actions.shape != expected:
            raise ValueError(f"actions must have shape {expected}, got {actions.shape}")
        flying = self._status == FLYING
        bad = flying & ~np.all(np.isfinite(actions), axis=-1)
        problem = "is not finite"
        if not bad.any():
            bad = flying & np.any((actions < 0.0) | (actions > 1.0), axis=-1)
            problem = "is outside [0, 1]"
        if bad.any():
            w, i = map(int, np.argwhere(bad)[0])
            raise ValueError(f"action of uav_{i} in world {w} {problem}: {actions[w, i].tolist()}")
        return actions

    def step(self, actions: np.ndarray):
        """Advance every world one env step.

        actions: (B, N, 3) in [0, 1]; rows of UAVs that are not flying are ignored.
        Returns (obs, rewards (B, N), terminations (B, N), truncations (B, N), info) where
        info holds "reward_terms", "status", "active" (UAVs that flew this step),
        "done_worlds" (B,), and with auto_reset "final_observation" / "final_status".
        """
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        actions = self.check_actions(actions)
        cfg = self.config
        flying = self._status == FLYING
        local = self._packed.local(self._index)
        accel = np.matmul(action_to_acceleration(actions, cfg.limits.a_max)[..., None, :],
                          local.rotation)[..., 0, :] * flying[..., None]
        path, vel, contacts = self._backend.advance(self._pos, self._vel, accel, flying)
        events = detect(path, self._index, flying, self._packed, cfg.limits.d_safe, contacts)
        self._pos = np.where(flying[..., None], path[-1], self._pos)
        self._vel = np.where(flying[..., None], vel, self._vel)
        self._index = events.corridor_index
        live_world = flying.any(axis=1)
        self._steps += live_world
        self._flight += flying
        self._status[events.collided] = COLLIDED
        self._status[events.breached] = BREACHED
        self._status[events.arrived] = ARRIVED
        terminated = events.collided | events.breached | events.arrived
        truncated = (self._status == FLYING) & (self._steps >= cfg.limits.t_max)[:, None]
        self._status[truncated] = TIMEOUT
        terms = reward_terms(events, flying, cfg.rewards)
        rewards = sum(terms[name] for name in TERMS)
        self._backend.park(self._status != FLYING)
        self._obs = self._observe()
        done = live_world & ~(self._status == FLYING).any(axis=1)
        info = {"reward_terms": terms, "status": self.status.copy(), "active": flying,
                "done_worlds": done}
        if self.auto_reset and done.any():
            info["final_observation"] = {k: v.copy() for k, v in self._obs.as_dict().items()}
            info["final_status"] = self._status.copy()
            info["final_flight_steps"] = self._flight.copy()
            self._reset_worlds(np.flatnonzero(done))
            self._obs = self._observe()
        return self._obs.as_dict(), rewards, terminated, truncated, info

    def _observe(self) -> Observation:
        local = self._packed.local(self._index)
        where = measure(local, self._pos)
        nxt = np.minimum(self._index + 1, self.num_corridors - 1)
        return observe(self._pos, self._vel, self._status == FLYING, self._index,
                       self.num_corridors, local, where, self._packed.shape_features(self._index),
                       self._packed.shape_features(nxt), self.config.observation,
                       self.config.limits.v_max)

    def observation(self) -> dict[str, np.ndarray]:
        """The current observation (copies)."""
        if self._obs is None:
            raise RuntimeError("call reset() first")
        return {k: v.copy() for k, v in self._obs.as_dict().items()}
