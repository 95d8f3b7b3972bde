"""Departure schedules and continuous flow (docs/design.md section 14), as arrays.

A *slot* is one of a world's N UAV rows; a *flight* is one trip of a slot from the first
entry disc to its end. Every slot goes through WAITING -> FLYING -> ended, and with
``TrafficConfig.continuous`` back to WAITING for its next flight. ``Traffic`` holds, per
world and slot, the current flight's number, its scheduled step, its spawn point and its
departure step, and decides who departs: ``CorridorBatch`` asks it at every reset and at the
end of every step. Everything is vectorised over worlds and slots; no Python loop runs per
UAV or per world.

Schedules (step s = the world's step count; a flight "departs at s" when it flies in step s):
- together: every flight is due the moment it is queued (the first N at step 0);
- waves: flight k of a world is due at (k // size) * interval;
- poisson: flight times are a Poisson process of `rate` per step (exponential gaps, drawn
  from the batch's RNG as flights are queued); flight k is due at floor(T_k).
Flights are numbered in the order their slots are queued (slot order within a step), and a
freed slot takes the next flight of the schedule, so its due step may already be past (it
then departs as soon as it can: a queue).

Streams: on a route a world is one stream of flights from its first entry disc; on a
corridor network with O origins, each origin of each world is a stream with a schedule of
its own (stream w * O + o: its slots are the UAVs of origin o, which keep their origin and
path from flight to flight), so the flight numbers, the Poisson clock and the spawn point
order below are per stream.

Spawn points: the first layer of the spawn grid (``spawn.spawn_offsets``), M points; each
stream draws a random order of them at reset and flight k uses point order[k mod M], so
consecutive flights use different points. A due flight departs when its point is *clear*:
no flying UAV is closer than ``clearance`` = d_safe + a_max dt^2 / 2 (how far a UAV at rest
gets in its first step) to it, and no flight of its stream numbered lower that departs in
the same step either. Until then it waits (at rest on its point, out of everyone's reach)
and its delay grows.
"""

from __future__ import annotations

import copy
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .config import Limits, SpawnConfig, TrafficConfig
from .names import FLYING, WAITING
from .routes import saved_array
from .spawn import spawn_offsets

IntArray = NDArray[np.int64]


class FlightRecords(NamedTuple):
    """One row per flight, (F,) arrays. Steps count from the world's reset.

    world, slot: where it flew (world index in its batch, UAV row). flight: its number in
    its world's episode (0, 1, ...). scheduled: the step the schedule asked for.
    queued: the step count when its slot took it (after the slot's previous flight ended;
    later than `scheduled` means it waited for a free slot). departure: the step it started
    flying (-1: it never departed). end: the step count when it ended (its own event, its
    flight limit, or the end of the episode). outcome: a status code: ARRIVED, COLLIDED,
    BREACHED, OBSTACLE, TIMEOUT (its flight limit, or still flying when the episode ended)
    or WAITING (never departed). censored: ended by the end of the episode (t_max of a
    world, or the horizon of a continuous one) while flying or waiting, not by an event or
    its own flight limit.
    """

    world: IntArray
    slot: IntArray
    flight: IntArray
    scheduled: IntArray
    queued: IntArray
    departure: IntArray
    end: IntArray
    outcome: NDArray[np.int8]
    censored: NDArray[np.bool_]

    @property
    def departed(self) -> NDArray[np.bool_]:
        return self.departure >= 0

    @property
    def delay(self) -> IntArray:
        """Steps each flight waited past its scheduled step (to the end for one that never
        departed)."""
        return np.where(self.departed, self.departure, self.end) - self.scheduled

    @property
    def slot_wait(self) -> IntArray:
        """Steps of each flight's delay spent waiting for a free slot (the rest waited for
        its spawn point): more slots (N) would have removed them."""
        return np.clip(self.queued - self.scheduled, 0, None)

    @property
    def travel(self) -> IntArray:
        """Steps each flight flew (0 for one that never departed)."""
        return np.where(self.departed, self.end - self.departure, 0)

    @property
    def count(self) -> int:
        """The number of flights (rows; ``len`` of a NamedTuple counts its fields)."""
        return len(self.world)

    @classmethod
    def concatenate(cls, parts: list[FlightRecords]) -> FlightRecords:
        """All rows of `parts` in order (no rows: an empty record)."""
        if not parts:
            return cls.empty()
        return cls(*(np.concatenate(column) for column in zip(*parts, strict=True)))

    @classmethod
    def empty(cls) -> FlightRecords:
        i = np.zeros(0, dtype=np.int64)
        return cls(i, i, i, i, i, i, i, np.zeros(0, dtype=np.int8), np.zeros(0, dtype=bool))


TRAFFIC_ARRAYS = ("due", "queued", "departure", "flight", "point", "issued", "clock", "order",
                  "stream")
"""The arrays of a Traffic state (what CorridorBatch.state_dict saves)."""


def groups(worlds: IntArray) -> tuple[IntArray, IntArray]:
    """For sorted world indices (C,): each entry's rank within its world and the index of
    its world's first entry."""
    first = np.searchsorted(worlds, worlds)
    return np.arange(len(worlds)) - first, first


class Traffic:
    """Schedule and departure state of B worlds x N slots (see the module docstring).

    Arrays (B, N) int64: due (scheduled step of the slot's current flight), queued (the step
    the slot took it), departure (-1 while waiting), flight (its number in its stream),
    point (its spawn point), stream (the slot's stream: w * origins + its origin); (B O,):
    issued (flights queued so far), clock (poisson: time of the last one queued); (B O, M):
    order (the stream's spawn point order).
    """

    def __init__(self, cfg: TrafficConfig, num_worlds: int, num_uavs: int, limits: Limits,
                 spawn: SpawnConfig, radius: float, origins: int = 1):
        self.cfg = cfg
        self.offsets = spawn_offsets(radius, spawn)                   # (M, 2)
        self.depth = spawn.depth
        self.clearance = limits.d_safe + 0.5 * limits.a_max * limits.dt ** 2
        self.flight_limit = limits.t_max
        self.episode_limit = cfg.horizon if cfg.continuous else limits.t_max
        b, n, m = num_worlds, num_uavs, len(self.offsets)
        self.origins = origins
        self.stream = np.repeat(np.arange(b) * origins, n).reshape(b, n)  # all at origin 0
        self.due = np.zeros((b, n), dtype=np.int64)
        self.queued = np.zeros((b, n), dtype=np.int64)
        self.departure = np.full((b, n), -1, dtype=np.int64)
        self.flight = np.zeros((b, n), dtype=np.int64)
        self.point = np.zeros((b, n), dtype=np.int64)
        self.issued = np.zeros(b * origins, dtype=np.int64)
        self.clock = np.zeros(b * origins)
        self.order = np.tile(np.arange(m), (b * origins, 1))

    # ------------------------------------------------------------------ queueing
    def reset(self, worlds: IntArray, rng: np.random.Generator,
              origin: IntArray | None = None) -> None:
        """New episodes in `worlds`: each slot's stream (origin: (W, N) the slots' origins,
        on a network), a new spawn point order per stream, every slot queued."""
        order = np.argsort(worlds)
        worlds = worlds[order]
        if origin is not None:
            self.stream[worlds] = worlds[:, None] * self.origins + origin[order]
        streams = (worlds[:, None] * self.origins + np.arange(self.origins)).reshape(-1)
        self.issued[streams] = 0
        self.clock[streams] = 0.0
        self.order[streams] = np.argsort(rng.random((len(streams), self.order.shape[1])),
                                         axis=1)
        n = self.due.shape[1]
        self.queue(np.repeat(worlds, n), np.tile(np.arange(n), len(worlds)), 0, rng)

    def queue(self, worlds: IntArray, slots: IntArray, now: int | IntArray,
              rng: np.random.Generator) -> None:
        """Give the slots (worlds, slots) (sorted by world, then slot) the next flights of
        their streams' schedule, `now` being the step count of their worlds (scalar or per
        entry). Poisson draws one exponential gap per flight from `rng` (in the order of
        the streams, then the slots)."""
        if not len(worlds):
            return
        streams = self.stream[worlds, slots]
        if self.origins > 1:         # (one stream per world on a route: already in order)
            by_stream = np.argsort(streams, kind="stable")
            worlds, slots, streams = worlds[by_stream], slots[by_stream], streams[by_stream]
            if np.ndim(now):
                now = np.asarray(now)[by_stream]
        rank, first = groups(streams)
        k = self.issued[streams] + rank                                # flight numbers
        last = np.r_[streams[1:] != streams[:-1], True]                # each stream's last
        cfg = self.cfg
        if cfg.schedule == "waves":
            due = (k // cfg.size) * cfg.interval
        elif cfg.schedule == "poisson":
            total = np.cumsum(rng.exponential(1.0 / cfg.rate, len(worlds)))
            before = np.where(first > 0, total[first - 1], 0.0)        # sums of earlier streams
            times = self.clock[streams] + (total - before)
            due = np.floor(times).astype(np.int64)
            self.clock[streams[last]] = times[last]
        else:
            due = np.broadcast_to(np.asarray(now, dtype=np.int64), k.shape)
        self.issued[streams[last]] = k[last] + 1
        self.due[worlds, slots] = due
        self.queued[worlds, slots] = now
        self.flight[worlds, slots] = k
        self.departure[worlds, slots] = -1
        self.point[worlds, slots] = self.order[streams, k % self.order.shape[1]]

    def spawn_points(self, worlds: IntArray, slots: IntArray, entry_center: np.ndarray,
                     entry_frame: np.ndarray) -> np.ndarray:
        """(C, 3) world positions of the spawn points of the slots' current flights, from each
        stream's entry disc (a world's first, or an origin of a network): centre (B O, 3)
        and frame (B O, 3, 3) rows (e_x, e_y, normal), by stream."""
        xy = self.offsets[self.point[worlds, slots]]                   # (C, 2)
        streams = self.stream[worlds, slots]
        frame = entry_frame[streams]
        return (entry_center[streams] + self.depth * frame[:, 2]
                + xy[:, :1] * frame[:, 0] + xy[:, 1:] * frame[:, 1])

    # ------------------------------------------------------------------ departing
    def departing(self, status: np.ndarray, positions: np.ndarray, steps: IntArray,
                  worlds: IntArray | None = None) -> tuple[IntArray, IntArray]:
        """The slots (worlds, slots) whose flight departs now, in `worlds` (default all):
        waiting, due (due <= the world's step count) and clear (see the module docstring).
        positions: (B, N, 3); a waiting slot's row is its spawn point."""
        due = (status == WAITING) & (self.due <= steps[:, None])
        if worlds is not None:
            due &= np.isin(np.arange(len(steps)), worlds)[:, None]
        if not due.any():
            return np.nonzero(due)
        w, i = np.nonzero(due)
        here = positions[w, i]                                          # (C, 3)
        d2 = np.sum((positions[w] - here[:, None]) ** 2, axis=-1)       # (C, N)
        close = d2 < self.clearance ** 2
        flying = status[w] == FLYING
        earlier = due[w] & (self.flight[w] < self.flight[w, i][:, None])
        if self.origins > 1:                       # flight numbers are per stream
            earlier &= self.stream[w] == self.stream[w, i][:, None]
        blocked = np.any(close & (flying | earlier), axis=1)
        return w[~blocked], i[~blocked]

    def depart(self, worlds: IntArray, slots: IntArray, steps: IntArray) -> None:
        self.departure[worlds, slots] = steps[worlds]

    # ------------------------------------------------------------------ ending
    def running(self, status: np.ndarray, steps: IntArray) -> NDArray[np.bool_]:
        """(B,) worlds whose episode goes on: continuous, before the horizon; else while a
        slot flies or waits."""
        live = ((status == FLYING) | (status == WAITING)).any(axis=1)
        return live & (steps < self.cfg.horizon) if self.cfg.continuous else live

    def finished(self, status: np.ndarray, steps: IntArray) -> NDArray[np.bool_]:
        """(B,) worlds whose episode is over after a step: continuous, at the horizon;
        else when no slot flies or waits."""
        if self.cfg.continuous:
            return steps >= self.cfg.horizon
        return ~((status == FLYING) | (status == WAITING)).any(axis=1)

    def truncated(self, status: np.ndarray, steps: IntArray,
                  flight_steps: IntArray) -> tuple[np.ndarray, np.ndarray]:
        """After a step's events: (cut, censored) (B, N). cut: the slots that end now by a
        limit (TIMEOUT): the world's episode limit (t_max, or the horizon when continuous)
        for every slot flying or waiting, and when continuous, a flight's own limit (t_max
        flight steps). censored: those cut by the episode limit."""
        live = (status == FLYING) | (status == WAITING)
        censored = live & (steps >= self.episode_limit)[:, None]
        if not self.cfg.continuous:
            return censored, censored
        return censored | ((status == FLYING) & (flight_steps >= self.flight_limit)), censored

    def records(self, worlds: IntArray, slots: IntArray, outcome: np.ndarray,
                steps: IntArray, censored: np.ndarray) -> FlightRecords:
        """The records of the flights of (worlds, slots) ending now with `outcome` (their
        status; WAITING for one that never departed)."""
        rows = (worlds, slots)                       # (fancy indexing copies)
        departure = self.departure[rows]
        return FlightRecords(worlds, slots, self.flight[rows], self.due[rows], self.queued[rows],
                             departure, steps[worlds],
                             np.where(departure >= 0, outcome, WAITING).astype(np.int8),
                             np.asarray(censored, dtype=bool))

    # ------------------------------------------------------------------ saving
    def copy(self) -> Traffic:
        """An independent copy: its own arrays, the schedule's constants shared."""
        other = copy.copy(self)
        for name in TRAFFIC_ARRAYS:
            setattr(other, name, getattr(self, name).copy())
        return other

    def arrays(self) -> dict[str, np.ndarray]:
        return {name: getattr(self, name).copy() for name in TRAFFIC_ARRAYS}

    def check(self, arrays: dict, status: np.ndarray,
              origin: IntArray | None = None) -> dict[str, np.ndarray]:
        """Copies of the arrays saved by ``arrays`` (a state saved before streams existed has
        none: each slot's stream is then that of its world and origin), checked against
        the slots' saved `status` (B, N) and, on a network, their `origin` (B, N):
        ValueError (one line) naming the first array of another shape or type, or with a
        value no schedule gives: steps or numbers below 0, a spawn point outside [0, M), an
        order that is not a permutation, a slot in another world's stream or another
        origin's, a WAITING slot that departed or a FLYING one that did not."""
        if not isinstance(arrays, dict):
            raise ValueError(f"saved traffic must be a dict of arrays (Traffic.arrays), got "
                             f"{type(arrays).__name__}")
        b = self.due.shape[0]
        streams = np.arange(b)[:, None] * self.origins + (0 if origin is None else origin)
        arrays = {"stream": np.broadcast_to(streams, self.stream.shape), **arrays}
        out = {}
        for name in TRAFFIC_ARRAYS:
            ours = getattr(self, name)
            out[name] = saved_array(arrays, name, f"saved traffic array {name!r}", ours.shape,
                                    name != "clock").astype(ours.dtype)
        m = self.order.shape[1]
        world = np.arange(b)[:, None]
        own_streams = (out["stream"] // self.origins == world) & (out["stream"] >= 0)
        if origin is not None:
            own_streams &= out["stream"] % self.origins == origin
        problems = (
            ("due", out["due"] < 0, "a step >= 0"),
            ("queued", out["queued"] < 0, "a step >= 0"),
            ("departure", out["departure"] < -1, "a step >= 0, or -1 (waiting)"),
            ("flight", out["flight"] < 0, "a flight number >= 0"),
            ("point", (out["point"] < 0) | (out["point"] >= m), f"a spawn point in [0, {m})"),
            ("stream", ~own_streams, "the stream of the slot's world (and origin)"),
            ("departure", (status == WAITING) & (out["departure"] != -1),
             "-1 for a WAITING slot"),
            ("departure", (status == FLYING) & (out["departure"] < 0),
             "the departure step of a FLYING slot"))
        for name, bad, what in problems:
            if bad.any():
                w, i = map(int, np.argwhere(bad)[0])
                raise ValueError(f"saved traffic {name} must hold {what}: uav_{i} in world "
                                 f"{w} has {int(out[name][w, i])}")
        if (out["issued"] < 0).any() or not (np.isfinite(out["clock"])
                                             & (out["clock"] >= 0)).all():
            raise ValueError("saved traffic issued and clock must be >= 0 (and finite)")
        if not (np.sort(out["order"], axis=1) == np.arange(m)).all():
            raise ValueError(f"saved traffic order must hold a permutation of the {m} spawn "
                             f"points per stream")
        return out

    def load(self, arrays: dict[str, np.ndarray]) -> None:
        """Set the arrays that ``check`` returned."""
        for name in TRAFFIC_ARRAYS:
            getattr(self, name)[...] = arrays[name]
