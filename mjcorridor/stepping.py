"""The step of a CorridorBatch as functions of ``(static, state)`` (docs/design.md section 16).

``step(static, state, actions)`` advances every world of a ``state.BatchState`` one env step
and returns a ``StepResult`` (the events, reward terms, rewards, terminations, truncations,
done worlds, the own-state rows of the observation and the traffic's flight records). It
works in place: it writes the state's arrays (or replaces them by new ones) and nothing
else; ``state.Static`` (the config, the corridor table, the paths) it only reads. The
numba kernels write their outputs in place and a batch's arrays are large, so no copy of
the state is made; a JAX port would return a new state instead, from the same arguments.
``observation(static, state)`` is the observation of a state; ``track``, ``depart`` and
``rebuild`` are what resets call too. Auto-reset, the safety filter and the checks of the
actions are ``CorridorBatch.step``'s: it is the stateful shell around these functions.

Both backends go through here: ``static.kernel`` set (backend "numba", the kinematic
backend) runs the compiled kinematic step of ``kernels.kinematic_step``; otherwise the
numpy reference (`numpy_events`), which also runs physics mode and the weather's motion.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .events import StepEvents, detect
from .kernels import kinematic_step, observe
from .kernels import own_state as own_state_kernel
from .kernels import track as track_kernel
from .kinematics import action_to_acceleration
from .names import ARRIVED, BREACHED, COLLIDED, FLYING, OBSTACLE, TIMEOUT, WAITING
from .observations import (
    Observation,
    Others,
    PathPosition,
    neighbor_tokens,
    own_state,
    shape_features,
)
from .obstacles import OBSTACLE_ARRAYS, advance, first_hit_substep
from .rewards import TERMS, reward_terms
from .routes import Local, Measure, measure
from .state import BatchState, Static
from .traffic import FlightRecords

NO_TYPES = np.zeros(0, dtype=np.int64)
"""The obstacle types of kernels.observe without obstacles."""


class StepResult(NamedTuple):
    """What ``step`` returns, (B, N) unless noted.

    events: events.StepEvents. terms: the reward terms by name (rewards.TERMS). rewards:
    their sum. terminated, truncated: per UAV (per flight under traffic). active: the UAVs
    that flew this step. done: (B,) worlds whose episode ended. own: the own-state rows of
    the next observation (observations.own_state). flights: under traffic the records of
    the flights that ended in this step (traffic.FlightRecords), else None."""

    events: StepEvents
    terms: dict[str, np.ndarray]
    rewards: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    active: np.ndarray
    done: np.ndarray
    own: np.ndarray
    flights: FlightRecords | None


def step(static: Static, state: BatchState, actions: np.ndarray) -> StepResult:
    """Advance every world of `state` one env step by valid (B, N, 3) float64 `actions` (the
    safety filter's, if any); the state is written in place (see the module docstring)."""
    cfg, s = static.config, state
    flying = s.status == FLYING
    moved, kept = None, None
    if s.obstacles is not None:  # moved first: physics mode puts them into MuJoCo
        if static.mode == "physics":   # a step MuJoCo refuses must leave them as they were
            kept = ({name: getattr(s.obstacles, name).copy() for name in OBSTACLE_ARRAYS},
                    s.rng.bit_generator.state)
        moved = advance(s.obstacles, s.rng, cfg.limits.dt, static.motion.substeps)
    if static.compiled:
        return compiled_step(static, s, actions, flying, moved)
    events = numpy_events(static, s, actions, flying, moved, kept)
    terms = reward_terms(events, flying, cfg.rewards)
    traffic = s.traffic
    live_world = (flying.any(axis=1) if traffic is None
                  else traffic.running(s.status, s.steps))
    s.flight_steps += flying
    s.status[events.collided] = COLLIDED
    s.status[events.breached] = BREACHED
    s.status[events.arrived] = ARRIVED
    s.status[events.obstacle] = OBSTACLE
    terminated = events.collided | events.breached | events.arrived | events.obstacle
    rewards = sum(terms[name] for name in TERMS)
    if traffic is not None:
        return traffic_end(static, s, StepResult(events, terms, rewards, terminated, None,
                                                 flying, None, own_states(static, s), None),
                           live_world)
    s.steps += live_world
    truncated = (s.status == FLYING) & (s.steps >= cfg.limits.t_max)[:, None]
    s.status[truncated] = TIMEOUT
    static.motion.park(s.status != FLYING)
    done = live_world & ~(s.status == FLYING).any(axis=1)
    return StepResult(events, terms, rewards, terminated, truncated, flying, done,
                      own_states(static, s), None)


def traffic_end(static: Static, state: BatchState, result: StepResult,
                live_world: np.ndarray) -> StepResult:
    """The end of a step under traffic, after the events' statuses and the own states
    (`result`, its truncated, done and flights to come; waiting slots' own rows zeros):
    the steps of the `live_world`s, the limits (TIMEOUT), the done worlds, and
    traffic_step's records and departures."""
    s, traffic = state, state.traffic
    s.steps += live_world
    truncated, censored = traffic.truncated(s.status, s.steps, s.flight_steps)
    never = truncated & (s.status == WAITING)
    s.status[truncated] = TIMEOUT
    static.motion.park(s.status != FLYING)
    done = live_world & traffic.finished(s.status, s.steps)
    own = result.own
    own[never] = 0.0
    flights = traffic_step(static, s, result.terminated | truncated, censored, done, own)
    return result._replace(truncated=truncated, done=done, flights=flights)


def numpy_events(static: Static, state: BatchState, actions: np.ndarray, flying: np.ndarray,
                 moved: np.ndarray | None, kept: tuple | None) -> StepEvents:
    """The reference step from the actions to the events (numpy, either mode): the motion
    backend's path, the obstacle hits, events.detect; updates positions, velocities,
    corridor indices and the corridor caches. kept: the obstacles' state and RNG state
    before `moved`, restored if MuJoCo refuses the step."""
    cfg, s, motion = static.config, state, static.motion
    local = s.local
    accel = np.einsum("...ji,...j->...i", local.rotation,   # standard -> world frame
                      action_to_acceleration(actions, cfg.limits.a_max))
    accel[~flying] = 0.0
    hit = None
    extra = {} if moved is None or static.mode != "physics" else {"obstacle_path": moved}
    try:
        path, vel, contacts = motion.advance(s.positions, s.velocities, accel, flying, **extra)
    except ValueError:
        if kept is not None:
            for name, value in kept[0].items():
                getattr(s.obstacles, name)[...] = value
            s.rng.bit_generator.state = kept[1]
        raise
    if moved is not None:
        hit = first_hit_substep(path, flying, moved, cfg.limits.d_safe + cfg.obstacles.radius)
        if extra:        # MuJoCo's UAV-obstacle contacts count too, as UAV-UAV ones do
            hit = np.minimum(hit, motion.obstacle_hit_substeps())
    events = detect(path, s.corridor_index, flying, static.packed, cfg.limits.d_safe, contacts,
                    local, hit, static.own_paths, static.backend)
    s.positions = np.where(flying[..., None], path[-1], s.positions)
    s.velocities = np.where(flying[..., None], vel, s.velocities)
    s.corridor_index = events.corridor_index
    s.where = events.where
    track(static, s, np.nonzero(events.exits))
    return events


def compiled_step(static: Static, state: BatchState, actions: np.ndarray, flying: np.ndarray,
                  moved: tuple | None) -> StepResult:
    """What step gives, by one call of the compiled kernels.kinematic_step (kinematic mode,
    backend "numba"): the events, reward terms, statuses, counters, truncations at t_max,
    done worlds and own states; under traffic its limits, records and departures are
    traffic_step's, as in the numpy step. The events' `where` is the measure after the exits'
    corridor changes, which is what the caches hold."""
    s, k, paths, traffic = state, static.kernel, static.own_paths, state.traffic
    live_world = None if traffic is None else traffic.running(s.status, s.steps)
    start, end = (k.no_obstacles, k.no_obstacles) if moved is None else moved
    s.positions, s.velocities, s.corridor_index, flags, counts, pairs, done, sums, own = (
        kinematic_step(
            np.ascontiguousarray(actions), s.positions, s.velocities, s.status,
            s.corridor_index, s.steps, s.flight_steps, tuple(s.local), tuple(s.where),
            static.packed_arrays(), k.no_paths if paths is None else paths.corridors,
            k.last if paths is None else paths.length - 1, start, end, k.obstacle_reach,
            k.limits, k.rewards, k.t_max, traffic is None, static.features, paths is not None,
            k.lookahead, k.inv_position, -1 if traffic is None else WAITING))
    collided, breached, arrived, obstacle, terminated, truncated = flags
    events = StepEvents(collided, breached, arrived, obstacle, *counts, pairs, s.corridor_index,
                        s.where)
    terms = dict(zip(TERMS, sums, strict=False))
    rewards = sums[-1]
    if k.integer_terms:     # an int coefficient gives numpy's integer term (and sum)
        for name in k.integer_terms:
            terms[name] = terms[name].astype(np.int64)
        rewards = sum(terms[name] for name in TERMS)
    result = StepResult(events, terms, rewards, terminated, truncated, flying, done, own, None)
    return result if traffic is None else traffic_end(static, s, result, live_world)


# ---------------------------------------------------------------------- traffic
def stream_discs(static: Static) -> tuple[np.ndarray, np.ndarray]:
    """Centre (B O, 3) and frame (B O, 3, 3) of each traffic stream's entry disc: every
    world's first entry disc, or on a network each origin disc of each world."""
    if static.nets is None:
        return static.packed.entry_center[:, 0], static.packed.entry_frame
    return (static.nets.origin_center.reshape(-1, 3),
            static.nets.origin_frame.reshape(-1, 3, 3))


def traffic_step(static: Static, state: BatchState, ended: np.ndarray, censored: np.ndarray,
                 done: np.ndarray, own: np.ndarray) -> FlightRecords:
    """Close the flights that `ended` this step (their records), queue the next flight of
    each of their slots (continuous flow, worlds not `done`) and start the flights that
    can depart; the own-state rows of the slots that changed are rewritten in `own`."""
    s = state
    traffic = s.traffic
    w, i = np.nonzero(ended)
    if traffic.cfg.continuous:  # a flight not yet due at the horizon was never a flight
        real = traffic.due[w, i] < s.steps[w]
        flights = traffic.records(w[real], i[real], s.status[w[real], i[real]], s.steps,
                                  censored[w[real], i[real]])
    else:
        flights = traffic.records(w, i, s.status[w, i], s.steps, censored[w, i])
    if traffic.cfg.continuous:
        again = ~done[w]
        w, i = w[again], i[again]
        traffic.queue(w, i, s.steps[w], s.rng)
        s.status[w, i] = WAITING
        s.positions[w, i] = traffic.spawn_points(w, i, *stream_discs(static))
        s.velocities[w, i] = 0.0
        s.corridor_index[w, i] = 0
        track(static, s, (w, i))
        own[w, i] = 0.0
    w, i = depart(static, s)
    if len(w):
        own[w, i] = own_rows(static, s, w, i)
    return flights


def depart(static: Static, state: BatchState, worlds: np.ndarray | None = None
           ) -> tuple[np.ndarray, np.ndarray]:
    """Start the flights that are due and clear (traffic.Traffic.departing), in `worlds`
    (default all): flying at rest from their spawn points from the next step on. Returns
    their (worlds, slots)."""
    s = state
    w, i = (_departing(s, worlds) if static.backend == "numba"
            else s.traffic.departing(s.status, s.positions, s.steps, worlds))
    if len(w):
        s.status[w, i] = FLYING
        s.velocities[w, i] = 0.0
        s.corridor_index[w, i] = 0
        s.flight_steps[w, i] = 0
        s.traffic.depart(w, i, s.steps)
        static.motion.launch(w, i, s.positions[w, i])
        track(static, s, (w, i))
    return w, i


def _departing(state: BatchState, worlds: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """traffic.Traffic.departing by the compiled cell list of kernels.blocked_departures
    (the same slots, in O(N) per world)."""
    from .kernels import blocked_departures
    traffic, status, (b, n) = state.traffic, state.status, state.status.shape
    due = (status == WAITING) & (traffic.due <= state.steps[:, None])
    if worlds is not None:
        due &= np.isin(np.arange(b), worlds)[:, None]
    w, i = np.nonzero(due)
    if not len(w):
        return w, i
    blocked = blocked_departures(state.positions.reshape(-1, 3), (status == FLYING).ravel(),
                                 due.ravel(), traffic.flight.ravel(), traffic.stream.ravel(),
                                 b, n, traffic.clearance ** 2)
    clear = ~blocked.reshape(b, n)[w, i]
    return w[clear], i[clear]


# ---------------------------------------------------------------------- corridor caches
def current(static: Static, index: np.ndarray, rows: tuple | None = None) -> np.ndarray:
    """The corridor numbers of path positions `index` of the UAVs at `rows` (None: all,
    (worlds,) whole worlds, (worlds, uavs) single UAVs); on a route, `index` itself."""
    if static.own_paths is None:
        return index
    corridors = static.own_paths.corridors
    if rows is not None and len(rows) == 2:
        return corridors[rows[0], rows[1], index]
    if rows is not None:
        corridors = corridors[rows[0]]
    return np.take_along_axis(corridors, index[..., None], axis=-1)[..., 0]


def rebuild(static: Static, state: BatchState) -> None:
    """Derive the shape features and the corridor caches from the routes and the state."""
    static.features = shape_features(static.packed.shape_table(), static.config.observation)
    state.local = static.packed.local(current(static, state.corridor_index))
    state.where = measure(state.local, state.positions)


def track(static: Static, state: BatchState,
          rows: tuple[np.ndarray] | tuple[np.ndarray, np.ndarray]) -> None:
    """Gather the current corridor of the UAVs at `rows` (whole worlds as a 1-tuple, or
    (worlds, uavs)) and measure their positions in it, into the per-UAV caches that the
    next step and observation read."""
    if not len(rows[0]):
        return
    s = state
    if static.compiled:               # the same, in one call of kernels.track
        n = s.status.shape[1]
        worlds, uavs = ((np.repeat(rows[0], n), np.tile(np.arange(n), len(rows[0])))
                        if len(rows) == 1 else rows)
        paths = static.own_paths
        track_kernel(tuple(s.local), static.packed_arrays(),
                     static.kernel.no_paths if paths is None else paths.corridors,
                     s.corridor_index, s.positions, *s.where,
                     np.asarray(worlds, dtype=np.int64), np.asarray(uavs, dtype=np.int64))
        return
    index = current(static, s.corridor_index[rows], rows)
    local = (static.packed.local(index, rows[0]) if len(rows) == 1
             else static.packed.local_at(rows[0], index))
    where = measure(local, s.positions[rows])
    for cache, new in zip(s.local + s.where, local + where, strict=True):
        cache[rows] = new


# ---------------------------------------------------------------------- observation
def path_position(static: Static, state: BatchState, sel) -> PathPosition | None:
    """The own-path positions of the worlds `sel` selects, or of the UAVs (worlds, slots)
    (then (C, 1) arrays); None on a route."""
    paths = static.own_paths
    if paths is None:
        return None
    rows = (None if isinstance(sel, slice) else sel if isinstance(sel, tuple)
            else (sel,))
    index = state.corridor_index[sel]
    last = index == paths.length[sel] - 1
    following = current(static, np.minimum(index + 1, paths.corridors.shape[-1] - 1), rows)
    position = PathPosition(current(static, index, rows),
                            np.where(last, static.num_corridors, following), index == 0, last)
    if isinstance(sel, tuple):        # single UAVs: (C, 1), as own_state takes them
        position = PathPosition(*(a[:, None] for a in position))
    return position


def own_states(static: Static, state: BatchState, worlds: np.ndarray | None = None
               ) -> np.ndarray:
    """Own-state rows of all worlds or of `worlds`; waiting slots see zeros (their
    corridor kind flags are both 0, which no UAV in a corridor has)."""
    s, cfg = state, static.config
    if static.compiled:
        b, n = s.status.shape
        rows = np.arange(b) if worlds is None else np.asarray(worlds, dtype=np.int64)
        return _compiled_own(static, s, np.repeat(rows, n), np.arange(len(rows) * n) % n,
                             s.traffic is not None).reshape(len(rows), n, -1)
    sel = slice(None) if worlds is None else worlds
    local, where = ((s.local, s.where) if worlds is None else
                    (Local(*(a[sel] for a in s.local)), Measure(*(a[sel] for a in s.where))))
    own = own_state(s.velocities[sel], s.corridor_index[sel], local, where,
                    static.features[sel], cfg.observation, cfg.limits.v_max,
                    path_position(static, s, sel))
    if s.traffic is not None:
        own[s.status[sel] == WAITING] = 0.0
    return own


def own_rows(static: Static, state: BatchState, worlds: np.ndarray, slots: np.ndarray
             ) -> np.ndarray:
    """(C, SELF_DIM) own-state rows of the slots (worlds, slots)."""
    if static.compiled:
        return _compiled_own(static, state, np.asarray(worlds, dtype=np.int64),
                             np.asarray(slots, dtype=np.int64), False)
    s, cfg, rows = state, static.config, (worlds, slots)
    return own_state(s.velocities[rows][:, None], s.corridor_index[rows][:, None],
                     Local(*(a[rows][:, None] for a in s.local)),
                     Measure(*(a[rows][:, None] for a in s.where)),
                     static.features[worlds], cfg.observation, cfg.limits.v_max,
                     path_position(static, s, rows))[:, 0]


def _compiled_own(static: Static, state: BatchState, worlds: np.ndarray, uavs: np.ndarray,
                  zero_waiting: bool) -> np.ndarray:
    """(C, SELF_DIM) own states of the UAVs (worlds, uavs) by kernels.own_state (the bits
    of observations.own_state); waiting slots zeros if `zero_waiting`."""
    s, k, paths, cfg = state, static.kernel, static.own_paths, static.config
    local, where = s.local, s.where
    return own_state_kernel(
        worlds, uavs, s.velocities, s.corridor_index, local.rotation, local.radius, where.q,
        where.wall, where.progress, static.features,
        k.no_paths if paths is None else paths.corridors,
        k.last if paths is None else paths.length, paths is not None,
        cfg.observation.lookahead, 1.0 / cfg.observation.position_scale,
        1.0 / cfg.limits.v_max, s.status, WAITING if zero_waiting else -1)


def tokens(static: Static, state: BatchState) -> tuple[np.ndarray, np.ndarray]:
    """The neighbour tokens and their mask of every UAV (observations.neighbor_tokens; one
    call of kernels.observe where the compiled step runs and it turns as np.matmul does)."""
    cfg, s, k = static.config, state, static.kernel
    others = None
    if s.obstacles is not None:
        others = Others(s.obstacles.positions, s.obstacles.velocities, s.obstacles.kinds + 1)
    if k is not None and k.observe:
        obs = cfg.observation
        return observe(s.positions, s.velocities, s.status == FLYING, s.local.rotation,
                       *((k.no_obstacles, k.no_obstacles, NO_TYPES) if others is None
                         else others),
                       k.inv_range, 1.0 / cfg.limits.v_max, k.neighbours, obs.max_neighbors,
                       obs.obstacle_slots, k.token_width, obs.token_types)
    return neighbor_tokens(s.positions, s.velocities, s.status == FLYING, s.local.rotation,
                           cfg.observation, cfg.limits.v_max, others, static.backend)


def observation(static: Static, state: BatchState, own: np.ndarray | None = None
                ) -> Observation:
    """The observation of `state` (own: its own-state rows, when a step gave them)."""
    return Observation(own_states(static, state) if own is None else own,
                       *tokens(static, state))
