"""Non-cooperative obstacles (docs/design.md section 12): static and mobile points, batched.

B worlds with M = static + mobile obstacles each, in a struct of (B, M, ...) arrays; the
first ``static`` columns are static, the rest mobile (``ObstacleState.kinds``). numpy only.

- ``draw``: at reset. Static obstacle j of a world gets a home point uniform in the volume
  of corridor order[j mod E] of its route, where order is a random order of the E eligible
  corridors: those whose exit disc centre lies at least clearance + r from the first entry
  disc centre, so that a region of positive volume is surely far enough (a short first
  torus of the curriculum is skipped). So the first E obstacles are in distinct corridors,
  as in HTransRL. Points within the clearance are redrawn in the same corridor (rejection
  sampling, at most DRAW_ROUNDS rounds). A mobile obstacle starts uniform in the route's
  box (corridor anchors and disc centres, enlarged by ``ObstacleConfig.margin``), also
  beyond the clearance, with a waypoint uniform in that box and a speed
  U(speed_min, speed_max). The clearance keeps the UAVs' spawn points, around the first
  entry disc centre, free (on a corridor network, around every origin disc's centre:
  ``draw(..., origins=...)``, distances to the nearest).
- ``advance``: one env step of S substeps; returns the (S+1, B, M, 3) path like the UAV
  path of ``events.detect`` (substep s is the segment path[s] -> path[s+1]).
- ``obstacle_hits``: the swept test of every UAV against every obstacle on every substep,
  the same closest-approach test as the UAV pairs of ``events``, after a bounding-ball
  prefilter; ``first_hit_substep``: the first hit substep of each UAV alone (what the batch
  needs).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .config import ObstacleConfig
from .geometry import TORUS, FloatArray, dot
from .routes import PackedRoutes, saved_array

STATIC, MOBILE = 0, 1
OBSTACLE_KINDS = ("static", "mobile")
DRAW_ROUNDS = 1000
"""Rounds of rejection sampling in `draw` before giving up with an error."""
DRAW_CANDIDATES = 256
"""Candidates per round of `draw`'s rejection sampling: each pending point gets
max(2, DRAW_CANDIDATES // pending) of them and keeps the first accepted one (still exact
rejection sampling), so that the few points of a reset need one round, mostly."""
BOUND_MARGIN = 1e-6
"""Slack on the bounding-ball prefilter of `obstacle_hits` and `first_hit_substep`, far
above rounding errors."""

BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]


OBSTACLE_ARRAYS = ("positions", "velocities", "home", "waypoint", "speed", "corridor", "box_low",
                   "box_high")
"""The per-world arrays of ObstacleState (what a saved batch state holds)."""


@dataclass
class ObstacleState:
    """Obstacles of B worlds, M = config.static + config.mobile each. Arrays:

    positions, velocities: (B, M, 3); a mobile obstacle's velocity is the one it moves on
      with (speed towards its waypoint), a static one's is zero (its jitter is not motion).
    home: (B, M, 3) a static obstacle's home point (a mobile one's: its start).
    waypoint: (B, M, 3) a mobile obstacle's current target (a static one's: its home).
    speed: (B, M) a mobile obstacle's current speed (0 for static ones).
    corridor: (B, M) index of the corridor holding a static obstacle (-1 for mobile ones).
    box_low, box_high: (B, 3) the box of mobile starts and waypoints of each world.
    kinds: (M,) STATIC or MOBILE.
    """

    config: ObstacleConfig
    positions: FloatArray
    velocities: FloatArray
    home: FloatArray
    waypoint: FloatArray
    speed: FloatArray
    corridor: IntArray
    box_low: FloatArray
    box_high: FloatArray
    kinds: IntArray

    @classmethod
    def empty(cls, num_worlds: int, config: ObstacleConfig) -> ObstacleState:
        """Zeroed state for num_worlds worlds; `draw` fills it."""
        b, m = int(num_worlds), config.static + config.mobile
        kinds = np.repeat([STATIC, MOBILE], [config.static, config.mobile]).astype(np.int64)
        return cls(config, np.zeros((b, m, 3)), np.zeros((b, m, 3)), np.zeros((b, m, 3)),
                   np.zeros((b, m, 3)), np.zeros((b, m)),
                   np.where(kinds == STATIC, 0, -1)[None].repeat(b, axis=0),
                   np.zeros((b, 3)), np.zeros((b, 3)), kinds)

    @property
    def num_worlds(self) -> int:
        return self.positions.shape[0]

    @property
    def num_obstacles(self) -> int:
        return self.positions.shape[1]

    def copy_rows(self, src: ObstacleState, src_rows: IntArray, worlds: IntArray) -> None:
        """Give world worlds[i] the obstacles of src's world src_rows[i] (same config)."""
        for name in OBSTACLE_ARRAYS:
            getattr(self, name)[worlds] = getattr(src, name)[src_rows]


def checked_state(saved, config: ObstacleConfig, num_worlds: int, num_corridors: int,
                  position_bound: float, speed_bound: float, name: str) -> ObstacleState:
    """An ObstacleState holding copies of the arrays a saved batch state holds (`saved`, by
    OBSTACLE_ARRAYS), for `num_worlds` worlds of `num_corridors` corridors; ValueError (one
    line, starting with `name`) naming the first array that is missing, of another shape or
    type, not finite, with a coordinate beyond `position_bound`, a speed below 0 or above
    `speed_bound`, a static obstacle outside the corridors (a mobile one's corridor is -1)
    or a box whose low corner is above its high one."""
    if not isinstance(saved, dict):
        raise ValueError(f"{name} must be a dict of obstacle arrays, got {type(saved).__name__}")
    state = ObstacleState.empty(num_worlds, config)
    for field in OBSTACLE_ARRAYS:
        into = getattr(state, field)
        value = saved_array(saved, field, f"{name} array {field!r}", into.shape,
                            field == "corridor")
        if not np.isfinite(value).all():
            raise ValueError(f"{name} array {field!r} must be finite")
        into[...] = value
    for field in ("positions", "home", "waypoint", "box_low", "box_high"):
        if (np.abs(getattr(state, field)) > position_bound).any():
            raise ValueError(f"{name} array {field!r} has a coordinate beyond "
                             f"+-{position_bound:g}")
    if ((state.speed < 0) | (state.speed > speed_bound)).any() or (
            _length(state.velocities) > speed_bound).any():
        raise ValueError(f"{name} speeds must be in [0, {speed_bound:g}]")
    static = state.kinds == STATIC
    good = np.where(static, (state.corridor >= 0) & (state.corridor < num_corridors),
                    state.corridor == -1)
    if not good.all():
        raise ValueError(f"{name} array 'corridor' must hold a corridor index in [0, "
                         f"{num_corridors}) for a static obstacle, -1 for a mobile one")
    if (state.box_low > state.box_high).any():
        raise ValueError(f"{name} box_low must not be above box_high")
    return state


class ObstacleHits(NamedTuple):
    """UAV-obstacle hits of one step. (B, N) unless noted.

    hit: the UAV came within the threshold of an obstacle on some substep.
    substep: the first such substep (S where none). obstacle: the lowest-index obstacle
    hit on that substep (-1 where none). pairs: (B, N, M) the UAV-obstacle pairs that came
    within the threshold on any substep.
    """

    hit: BoolArray
    substep: IntArray
    obstacle: IntArray
    pairs: BoolArray


def route_box(packed: PackedRoutes, worlds: IntArray, margin: float
              ) -> tuple[FloatArray, FloatArray]:
    """(W, 3) low and high corners of the box of the corridor anchors and disc centres of
    each world's route, enlarged by `margin` on every side."""
    points = np.concatenate([packed.anchor[worlds], packed.entry_center[worlds],
                             packed.exit_center[worlds]], axis=1)
    return points.min(axis=1) - margin, points.max(axis=1) + margin


def _in_box(low: FloatArray, high: FloatArray, u: FloatArray) -> FloatArray:
    return low + (high - low) * u


def _corridor_points(rng: np.random.Generator, kind: IntArray, radius: FloatArray,
                     length: FloatArray, major: FloatArray, mu: FloatArray
                     ) -> tuple[FloatArray, BoolArray]:
    """Candidates (P, 3) in the corridors' standard frames and whether each is accepted.

    Uniform in the volume: a point of the cross-section disc (r sqrt(u), uniform angle),
    placed at a uniform axial position (cylinder) or arc angle (torus); for a torus the
    volume element grows with the distance R + a from the axis, so a candidate at in-plane
    offset a is kept with probability (R + a) / (R + r) (at least (R - r) / (R + r) > 0).
    """
    u = rng.random((len(kind), 5))
    rho = radius * np.sqrt(u[:, 0])
    psi = 2.0 * np.pi * u[:, 1]
    a, b = rho * np.cos(psi), rho * np.sin(psi)
    torus = kind == TORUS
    angle = mu + (0.5 * np.pi - mu) * u[:, 2]
    ring = major + a
    q = np.where(torus[:, None],
                 np.stack([ring * np.cos(angle), ring * np.sin(angle), b], axis=-1),
                 np.stack([a, b, (u[:, 2] - 0.5) * length], axis=-1))
    keep = ~torus | (u[:, 3] * (major + radius) < ring)
    return q, keep


def _tries(pending: int) -> int:
    """Candidates per pending point in a round of `draw`."""
    return max(2, DRAW_CANDIDATES // max(pending, 1))


def _first_accepted(keep: BoolArray) -> tuple[BoolArray, IntArray]:
    """keep: (P, T) whether each of the T candidates of each pending point is accepted.
    Returns which points got one and, for those, the flat index of their first."""
    done = keep.any(axis=1)
    first = np.flatnonzero(done) * keep.shape[1] + keep[done].argmax(axis=1)
    return done, first


def _draw_static(state: ObstacleState, worlds: IntArray, packed: PackedRoutes,
                 rng: np.random.Generator, origins: FloatArray) -> None:
    cfg, w, k = state.config, len(worlds), packed.num_corridors
    reach = np.linalg.norm(packed.exit_center[worlds][:, :, None] - origins[:, None],
                           axis=-1).min(axis=2)                              # (W, K)
    eligible = reach >= cfg.clearance + packed.radius[worlds]                # (W, K)
    count = eligible.sum(axis=1)
    if not count.all():
        raise ValueError(f"no corridor of world {worlds[np.argmin(count)]} has its exit disc "
                         f"beyond ObstacleConfig.clearance={cfg.clearance:g} + r of the first "
                         "entry disc centre, so none can hold a static obstacle")
    order = np.argsort(rng.random((w, k)) + ~eligible, axis=1)              # eligible first
    corridor = order[np.arange(w)[:, None], np.arange(cfg.static) % count[:, None]]
    # one item per (world, static obstacle), in row-major order
    item_world = np.repeat(np.arange(w), cfg.static)
    r, c = worlds[item_world], corridor.reshape(-1)
    kind, radius, length = packed.kind[r, c], packed.radius[r, c], packed.length[r, c]
    major, mu = packed.major[r, c], packed.mu[r, c]
    rotation, anchor, item_origin = packed.rotation[r, c], packed.anchor[r, c], origins[item_world]
    home = np.zeros((w * cfg.static, 3))
    pending = np.arange(w * cfg.static)
    for _ in range(DRAW_ROUNDS):
        if not len(pending):
            break
        tries = _tries(len(pending))
        at = np.repeat(pending, tries)
        q, keep = _corridor_points(rng, kind[at], radius[at], length[at], major[at], mu[at])
        p = np.einsum("pji,pj->pi", rotation[at], q) + anchor[at]
        off = p[:, None] - item_origin[at]
        keep &= dot(off, off).min(axis=1) >= cfg.clearance * cfg.clearance
        done, first = _first_accepted(keep.reshape(-1, tries))
        home[pending[done]] = p[first]
        pending = pending[~done]
    if len(pending):
        i, j = divmod(int(pending[0]), cfg.static)
        raise ValueError(f"no point of corridor_{corridor[i, j]} of world "
                         f"{worlds[i]} found beyond ObstacleConfig.clearance="
                         f"{cfg.clearance:g} of the first entry disc centre (every "
                         f"origin's on a network) in {DRAW_ROUNDS} rounds")
    home = home.reshape(w, cfg.static, 3)
    m = slice(0, cfg.static)
    state.home[worlds, m] = state.positions[worlds, m] = state.waypoint[worlds, m] = home
    state.velocities[worlds, m] = 0.0
    state.speed[worlds, m] = 0.0
    state.corridor[worlds, m] = corridor


def _draw_mobile(state: ObstacleState, worlds: IntArray, packed: PackedRoutes,
                 rng: np.random.Generator, origins: FloatArray) -> None:
    cfg, w = state.config, len(worlds)
    low, high = route_box(packed, worlds, cfg.margin)
    start = np.zeros((w * cfg.mobile, 3))            # one item per (world, mobile obstacle)
    item_world = np.repeat(np.arange(w), cfg.mobile)
    pending = np.arange(w * cfg.mobile)
    for _ in range(DRAW_ROUNDS):
        if not len(pending):
            break
        tries = _tries(len(pending))
        at = item_world[np.repeat(pending, tries)]
        p = _in_box(low[at], high[at], rng.random((len(at), 3)))
        off = p[:, None] - origins[at]
        keep = dot(off, off).min(axis=1) >= cfg.clearance * cfg.clearance
        done, first = _first_accepted(keep.reshape(-1, tries))
        start[pending[done]] = p[first]
        pending = pending[~done]
    if len(pending):
        world = worlds[item_world[pending[0]]]
        raise ValueError(f"no start of a mobile obstacle in world {world} lies beyond"
                         f" ObstacleConfig.clearance={cfg.clearance:g} of the first entry disc "
                         f"centre (every origin's on a network) in {DRAW_ROUNDS} rounds")
    m = slice(cfg.static, cfg.static + cfg.mobile)
    state.box_low[worlds], state.box_high[worlds] = low, high
    state.home[worlds, m] = state.positions[worlds, m] = start.reshape(w, cfg.mobile, 3)
    state.waypoint[worlds, m] = _in_box(low[:, None], high[:, None],
                                        rng.random((w, cfg.mobile, 3)))
    state.speed[worlds, m] = rng.uniform(cfg.speed_min, cfg.speed_max, (w, cfg.mobile))
    state.corridor[worlds, m] = -1
    state.velocities[worlds, m] = _heading(state.positions[worlds, m],
                                           state.waypoint[worlds, m], state.speed[worlds, m])


def _heading(position: FloatArray, waypoint: FloatArray, speed: FloatArray) -> FloatArray:
    """Velocity of `speed` from position towards waypoint (zero where they coincide)."""
    to = waypoint - position
    dist = _length(to)
    return _times(to, speed / np.where(dist > 0, dist, 1.0))


def _length(vectors: FloatArray) -> FloatArray:
    """Lengths of (..., 3) vectors, summed as geometry.dot does, in fewer numpy calls."""
    square = vectors * vectors
    length = square[..., 0] + square[..., 1]
    length += square[..., 2]
    return np.sqrt(length, out=length)


def _times(vectors: FloatArray, factor: FloatArray) -> FloatArray:
    """(..., 3) vectors times a factor (...) each: vectors * factor[..., None], with the
    factor repeated first (numpy's broadcast loops over 3 elements are slow)."""
    return vectors * np.repeat(factor, 3).reshape(vectors.shape)


def draw(state: ObstacleState, worlds: IntArray, packed: PackedRoutes,
         rng: np.random.Generator, origins: FloatArray | None = None) -> None:
    """Draw new obstacles for each world in `worlds` (rows of state), on their routes in
    `packed` (see the module docstring). origins: (W, O, 3) the centres the clearance is
    kept from, the origin discs of a network (default: each route's first entry disc).
    Raises ValueError when the clearance leaves no room (rejection sampling, DRAW_ROUNDS
    rounds)."""
    worlds = np.asarray(worlds, dtype=np.int64).reshape(-1)
    if not len(worlds):
        return
    if origins is None:
        origins = packed.entry_center[worlds, :1]
    if state.config.static:
        _draw_static(state, worlds, packed, rng, origins)
    if state.config.mobile:
        _draw_mobile(state, worlds, packed, rng, origins)


def place(state: ObstacleState, worlds: IntArray, positions: FloatArray) -> None:
    """Move the obstacles of `worlds` to `positions` (W, M, 3): static ones get it as their
    home point, mobile ones head from it to their current waypoint at their speed."""
    state.positions[worlds] = positions
    static = state.kinds == STATIC
    state.home[worlds[:, None], np.flatnonzero(static)] = positions[:, static]
    state.velocities[worlds] = np.where(
        static[None, :, None], 0.0,
        _heading(positions, state.waypoint[worlds], state.speed[worlds]))


def advance(state: ObstacleState, rng: np.random.Generator, dt: float, substeps: int = 1
            ) -> FloatArray:
    """Move every obstacle one env step of `substeps` substeps of dt / substeps; updates
    `state` in place and returns the path (S+1, B, M, 3), path[0] the old positions.

    Static: with jitter > 0, the position becomes home + jitter * N(0, 1) per axis (a fresh
    offset from home each step, not a random walk), reached linearly over the substeps;
    else it stays at home.
    Mobile: straight towards the waypoint at the current speed. A substep in which the
    waypoint is within reach ends exactly on the waypoint (the rest of that substep is
    forfeited, so the path stays exactly piecewise linear through the waypoints); then a
    new waypoint (uniform in the box) and speed (U(speed_min, speed_max)) are drawn and
    followed from the next substep on.
    Random numbers, in this order: the jitter offsets (B, static, 3) once per step (when
    jitter > 0); on each substep, for the K mobile obstacles that reached their waypoint
    (in np.nonzero order over (B, M)), K x 3 uniforms for the waypoints, then K for speeds.
    """
    cfg = state.config
    steps = int(substeps)
    if steps < 1:
        raise ValueError(f"substeps must be >= 1, got {substeps!r}")
    h = dt / steps
    b, m = state.positions.shape[:2]
    path = np.empty((steps + 1, b, m, 3))
    path[0] = state.positions
    s_ = slice(0, cfg.static)
    if cfg.static:
        start = state.positions[:, s_]
        if cfg.jitter > 0:
            end = state.home[:, s_] + cfg.jitter * rng.standard_normal((b, cfg.static, 3))
            if steps > 1:
                frac = (np.arange(1, steps) / steps)[:, None, None, None]
                path[1:-1, :, s_] = start + frac * (end - start)
            path[-1, :, s_] = end
        else:
            path[1:, :, s_] = start
    if cfg.mobile:
        mob = slice(cfg.static, m)
        p = state.positions[:, mob]
        waypoint, speed = state.waypoint[:, mob], state.speed[:, mob]
        low, high = state.box_low[:, None], state.box_high[:, None]
        for s in range(steps):
            to = waypoint - p
            dist = _length(to)
            reach = speed * h
            reached = dist <= reach
            p = p + _times(to, reach / np.where(reached, 1.0, dist))
            if reached.any():
                w, j = np.nonzero(reached)
                p[w, j] = waypoint[w, j]
                waypoint[w, j] = _in_box(low[w, 0], high[w, 0], rng.random((len(w), 3)))
                speed[w, j] = cfg.speed_min + (cfg.speed_max - cfg.speed_min) * rng.random(
                    len(w))
            path[s + 1, :, mob] = p
        state.velocities[:, mob] = _heading(p, waypoint, speed)
    state.positions[...] = path[-1]
    return path


def swept_within(start: FloatArray, end: FloatArray, threshold: float) -> BoolArray:
    """Whether a relative position moving straight from `start` to `end` (..., 3) comes
    closer than `threshold` to zero: the closest-approach test of events.swept_close_pairs."""
    dd = end - start
    dd2 = dot(dd, dd)
    t = dot(start, dd) / np.where(dd2 > 0, -dd2, -1.0)
    np.minimum(np.maximum(t, 0.0, out=t), 1.0, out=t)                    # clipped to [0, 1]
    closest = start + _times(dd, t)
    return dot(closest, closest) < threshold * threshold


def worlds_last(points: FloatArray, scale: float = 1.0) -> FloatArray:
    """(3, X, B) contiguous copy of (B, X, 3) points times `scale`: the layout of
    `squared_distances`."""
    out = np.empty(points.shape[::-1])
    return np.multiply(points.transpose(2, 1, 0), scale, out=out)


def squared_distances(others: FloatArray, own: FloatArray) -> FloatArray:
    """(N, M, B) squared distances |others[:, j, b] - own[:, i, b]|^2 of (3, M, B) and
    (3, N, B) points (coordinates first, worlds last: `worlds_last`), summed over the
    coordinates in order as geometry.dot does. Worlds come last so that numpy's loops run
    along B, not along the few UAVs or obstacles."""
    dist2 = np.subtract(others[0], own[0, :, None])                          # (N, M, B)
    np.multiply(dist2, dist2, out=dist2)
    term = np.empty_like(dist2)
    for a in (1, 2):
        np.subtract(others[a], own[a, :, None], out=term)
        np.multiply(term, term, out=term)
        dist2 += term
    return dist2


def _reach(path: FloatArray, where: BoolArray | None = None) -> float:
    """sqrt(3) / 2 times the sum over the substeps of the largest move along an axis of the
    points of `path` (S+1, B, X, 3) (those of the (B, X) mask `where`): a bound on the
    distance of every such point from the midpoint of its first and last position."""
    moves = np.subtract(path[1:], path[:-1]).reshape(len(path) - 1, -1)
    np.abs(moves, out=moves)
    if where is not None:
        moves = np.where(np.repeat(where.reshape(-1), 3), moves, 0.0)
    return 0.5 * np.sqrt(3.0) * float(moves.max(axis=1).sum())


def _ends_sum(path: FloatArray) -> FloatArray:
    """(3, X, B) sums of the first and last positions of `path` (S+1, B, X, 3): twice the
    midpoints."""
    ends = np.empty(path.shape[:0:-1])
    return np.add(path[0].transpose(2, 1, 0), path[-1].transpose(2, 1, 0), out=ends)


def _near_pairs(uav_path: FloatArray, uav_flying: BoolArray, obstacle_path: FloatArray,
                threshold: float) -> tuple[IntArray, IntArray, IntArray, BoolArray]:
    """(w, i, j) of the flying UAV-obstacle pairs that may come within the threshold, and
    (S, P) whether each does on each substep (the exact swept test).

    The prefilter: every UAV and obstacle stays within a ball about the midpoint of its
    first and last position whose radius is at most half its path length, so at most
    `_reach` of the flying UAVs (of the obstacles) of the batch; pairs whose midpoints are
    farther apart than the two bounds plus the threshold (and BOUND_MARGIN) cannot come
    within it. The distances are computed worlds last (`squared_distances`) between twice
    the midpoints (exact halves apart), those of the UAVs that do not fly at infinity."""
    bound = _reach(uav_path, uav_flying) + _reach(obstacle_path) + (threshold + BOUND_MARGIN)
    own = _ends_sum(uav_path)
    np.copyto(own, np.inf, where=~uav_flying.T)
    near = squared_distances(_ends_sum(obstacle_path), own) < 4.0 * bound * bound  # (N, M, B)
    (s1, b, n), m = uav_path.shape[:3], obstacle_path.shape[2]
    i, rest = np.divmod(np.flatnonzero(near), m * b)
    j, w = np.divmod(rest, b)
    rel = np.take(uav_path.reshape(s1, b * n, 3), w * n + i, axis=1)        # (S+1, P, 3)
    rel -= np.take(obstacle_path.reshape(s1, b * m, 3), w * m + j, axis=1)
    return w, i, j, swept_within(rel[:-1], rel[1:], threshold)


def _check_paths(uav_path: FloatArray, obstacle_path: FloatArray) -> int:
    steps, b = uav_path.shape[0] - 1, uav_path.shape[1]
    if steps < 1 or obstacle_path.shape[:2] != (steps + 1, b):
        raise ValueError(f"obstacle path {obstacle_path.shape} does not match the UAV path "
                         f"{uav_path.shape}")
    return steps


def obstacle_hits(uav_path: FloatArray, uav_flying: BoolArray, obstacle_path: FloatArray,
                  threshold: float) -> ObstacleHits:
    """Swept UAV-obstacle test on every substep: UAV i and obstacle m move straight from
    path[s] to path[s+1] during substep s; a hit when they come closer than `threshold`
    (Limits.d_safe + ObstacleConfig.radius).

    uav_path: (S+1, B, N, 3). uav_flying: (B, N), others never hit. obstacle_path:
    (S+1, B, M, 3) from `advance`. Only the pairs that a bounding-ball prefilter keeps
    (`_near_pairs`) are tested exactly. `first_hit_substep` gives the substep alone,
    faster.
    """
    steps = _check_paths(uav_path, obstacle_path)
    b, n, m = uav_path.shape[1], uav_path.shape[2], obstacle_path.shape[2]
    close = np.zeros((steps, b, n, m), dtype=bool)
    if m and n and uav_flying.any():
        w, i, j, pair_close = _near_pairs(uav_path, uav_flying, obstacle_path, threshold)
        close[:, w, i, j] = pair_close
    per_uav = close.any(axis=-1)                                            # (S, B, N)
    hit = per_uav.any(axis=0)
    substep = np.where(hit, per_uav.argmax(axis=0), steps)
    at = close[np.minimum(substep, max(steps - 1, 0)), np.arange(b)[:, None], np.arange(n)]
    obstacle = np.where(hit, at.argmax(axis=-1) if m else 0, -1)
    return ObstacleHits(hit, substep, obstacle, close.any(axis=0))


def first_hit_substep(uav_path: FloatArray, uav_flying: BoolArray, obstacle_path: FloatArray,
                      threshold: float) -> IntArray:
    """(B, N) the first substep on which each UAV hits an obstacle (S where none): what
    `obstacle_hits(...).substep` gives, without the rest."""
    steps = _check_paths(uav_path, obstacle_path)
    b, n, m = uav_path.shape[1], uav_path.shape[2], obstacle_path.shape[2]
    substep = np.full((b, n), steps, dtype=np.int64)
    if m and n and uav_flying.any():
        w, i, _, pair_close = _near_pairs(uav_path, uav_flying, obstacle_path, threshold)
        hit = pair_close.any(axis=0)
        if steps == 1:
            substep[w[hit], i[hit]] = 0
        elif hit.any():
            # the earliest substep over each UAV's pairs
            np.minimum.at(substep, (w[hit], i[hit]), pair_close[:, hit].argmax(axis=0))
    return substep
