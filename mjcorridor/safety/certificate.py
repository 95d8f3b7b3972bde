"""The certified safe set of the safety filter and the exact check of a candidate action
(docs/safety.md, "The certificate").

A UAV's *braking path* is where it goes if it brakes from now on: the recovery action
``brake`` (full a_max against the velocity, or exactly to rest when slower than a_max dt)
keeps its direction, so its end-of-step points are c + s_k v/|v| on one straight segment,
s_k the cumulative braking distances (trapezoids of the speeds |v|, |v| - a_max dt, ...,
0: the kinematic integrator's own positions). The safe set S is the states where, for
every flying UAV,
- wall: each end-of-step point of its braking path lies inside the corridor it is in at
  that step (the wall by ``margin``; a step that passes its corridor's exit plane does so
  inside the exit disc shrunk by ``margin`` and moves it on to the next corridor, at most
  once; the final exit is the arrival, after which nothing is checked);
- obstacles: its braking path keeps d_safe + radius + margin (the clearance) from where
  every sensed obstacle goes, at its present velocity, until the UAV has stopped, and the
  path's end keeps it from the obstacle's whole future ray (a static obstacle: a point);
- pairs: for every sensed pair and every braking step k = 0..K, the segments the two UAVs
  run along in step k of their braking (the same time index; after K steps both are at
  rest) are at least d_safe + margin apart.

An action is *certified* when the step it gives (the batch's integrator, speed clip
included) ends in S *and* the step's straight segment keeps the same clearances: for a
pair, the step's segment and each step of the new braking path stay on the UAV's own side
of the plane of the braking step of the same time index (the step: k = 0; the new path's
step m: k = m + 1), the plane through the closest points of the pair's two braking segments
of step k, with the slack over the clearance split between the two in proportion to their
closing speeds (pair_planes; both UAVs compute the same plane and split from the same two
states, so whatever each of them flies, at every time index their segments stay the full
clearance apart).

Braking is always certified from a state in S: its step is the braking path's step 0 and
its new braking path's step m is the old one's step m + 1, so every condition above
carries over. That is the invariance proof the filter rests on: it flies the nominal action
if it is certified, else the closest certified candidate, and the brake when no other is.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..config import Limits
from ..geometry import segment_crosses_disc
from ..kinematics import integrate
from ..routes import Local, measure

RAY = 1e4
"""Steps of an obstacle's future taken as its whole ray."""
SPLIT = 1e-3
"""Closing speed (x v_max) added to both of a pair's closing speeds before the slack is
split in their proportion (pair_planes): half each where neither closes, and a split that
changes continuously with the velocities (a rounding error cannot swing it)."""
ROUNDING = 1e-9
"""Length of a pair's slack each of its UAVs keeps before the rest is split (pair_planes):
a UAV that does not close has a share of 0, its own braking segment touches its bound, and
this keeps the brake certified through the rounding of the check's sums."""


def braking_steps(limits: Limits) -> int:
    """Steps a UAV at v_max needs to brake to rest at a_max."""
    return int(np.ceil(limits.v_max / (limits.a_max * limits.dt) - 1e-9))


def braking_distances(speed: np.ndarray, limits: Limits) -> np.ndarray:
    """(..., K+1) cumulative distance after 0, 1, ..., K braking steps from `speed` (...)."""
    k = np.arange(braking_steps(limits) + 1, dtype=float)
    u = np.maximum(speed[..., None] - k * limits.a_max * limits.dt, 0.0)
    moved = 0.5 * (u[..., :-1] + u[..., 1:]) * limits.dt
    return np.concatenate([np.zeros(speed.shape + (1,)), np.cumsum(moved, axis=-1)], axis=-1)


def brake(v: np.ndarray, limits: Limits) -> np.ndarray:
    """The recovery action's acceleration (..., 3): a_max against the velocity v, or the
    acceleration that stops it within the step when it is slower than a_max dt."""
    speed = np.linalg.norm(v, axis=-1, keepdims=True)
    scale = np.minimum(limits.a_max / np.maximum(speed, 1e-300), 1.0 / limits.dt)
    return -v * scale


def _unit(d: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(d, axis=-1, keepdims=True)
    return np.where(norm > 0.0, d / np.where(norm > 0.0, norm, 1.0), 0.0)


def segment_distance(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Closest points (x on p0-p1, y on q0-q1; (..., 3) each) of two segments, any of them
    possibly a point (Ericson, Real-Time Collision Detection, section 5.1.9)."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e = np.sum(d1 * d1, axis=-1), np.sum(d2 * d2, axis=-1)
    b, c, f = np.sum(d1 * d2, axis=-1), np.sum(d1 * r, axis=-1), np.sum(d2 * r, axis=-1)
    tiny = 1e-18
    denom = a * e - b * b
    s = np.where(denom > tiny * np.maximum(a * e, tiny),
                 np.clip((b * f - c * e) / np.where(denom > 0, denom, 1.0), 0.0, 1.0), 0.0)
    s = np.where(a > tiny, s, 0.0)
    t = np.where(e > tiny, (b * s + f) / np.where(e > tiny, e, 1.0), 0.0)
    # t outside [0, 1], or q a point: clamp t and take the s closest to its point
    t_c = np.clip(t, 0.0, 1.0)
    s = np.where(((t != t_c) | (e <= tiny)) & (a > tiny),
                 np.clip((b * t_c - c) / np.where(a > tiny, a, 1.0), 0.0, 1.0), s)
    return p0 + s[..., None] * d1, q0 + t_c[..., None] * d2


def point_segment_distance(p: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Distance of points p from the segments q0-q1 (broadcast, (..., 3))."""
    d = q1 - q0
    dd = np.sum(d * d, axis=-1)
    t = np.clip(np.sum((p - q0) * d, axis=-1) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    return np.linalg.norm(p - q0 - t[..., None] * d, axis=-1)


class State(NamedTuple):
    """What the check needs of R flying UAVs (flat rows): position c, velocity v (R, 3); the
    corridor they are in (here) and the next one on their route or own path (there; R rows
    of Local each), whether there is a next one (has_next) and whether here / there is the
    final corridor (R,); the separating planes of their sensed pairs per braking step
    (pair_planes: normal (R, P, K+1, 3), bound (R, P, K+1): a point x is on the UAV's side
    of plane k when normal . x <= bound; padded rows have a zero normal and bound 0) and
    the sensed obstacles (position and velocity (R, M, 3), clearance (R, M): d_safe +
    radius + margin, -inf where none)."""

    c: np.ndarray
    v: np.ndarray
    here: Local
    there: Local
    has_next: np.ndarray
    here_last: np.ndarray
    there_last: np.ndarray
    normal: np.ndarray
    bound: np.ndarray
    obstacle: np.ndarray
    obstacle_velocity: np.ndarray
    clearance: np.ndarray

    def rows(self, idx: np.ndarray) -> State:
        """The same for the rows idx only."""
        return State(*(Local(*(f[idx] for f in part)) if isinstance(part, Local)
                       else part[idx] for part in self))


def braking_trajectory(c: np.ndarray, v: np.ndarray, limits: Limits) -> np.ndarray:
    """(..., K+2, 3) where (c, v) is at the end of each of K+1 braking steps from now and
    one more: c + s_k v/|v| for k = 0..K, then the point of rest again (P_{K+1} = P_K), so
    that step k of the braking runs along the segment P_k-P_{k+1} for k = 0..K."""
    s = braking_distances(np.linalg.norm(v, axis=-1), limits)
    s = np.concatenate([s, s[..., -1:]], axis=-1)
    return c[..., None, :] + s[..., None] * _unit(v)[..., None, :]


def pair_planes(c: np.ndarray, v: np.ndarray, sensed: np.ndarray, clearance: float,
                limits: Limits, backend: str = "numpy") -> tuple[np.ndarray, np.ndarray]:
    """The separating planes of every pair (B, N, N) and braking step k = 0..K (K =
    braking_steps): normal (B, N, N, K+1, 3) from UAV i towards UAV j along the closest
    points x (i's) and y (j's) of the two UAVs' braking segments of step k (the same time
    index: braking_trajectory), and the bound n . x + ROUNDING + alpha (|y - x| -
    clearance - 2 ROUNDING) of UAV i (n . point <= bound: its side). The slack
    |y - x| - clearance goes to the two (after ROUNDING each) in proportion to how fast
    each closes along n (alpha = w_i / (w_i + w_j), w_i = max(v_i . n, 0) + SPLIT v_max,
    w_j = max(-v_j . n, 0) + SPLIT v_max: a half each where neither closes), so the two
    bounds leave the clearance between them. Zero normal and bound 0 where not `sensed`;
    where the two segments touch (not in S) the normal is that of the centres. Both UAVs
    of a pair get the same plane (the lower-numbered one's closest points), its normal
    reversed. backend "numba": the same, compiled pair by pair (safety.compiled)."""
    if backend == "numba":
        rows = np.arange(sensed.shape[0] * sensed.shape[1]).reshape(sensed.shape[:2])
        normal, bound = compiled_planes(c, v, sensed, rows, rows.size, clearance, limits)
        return normal.reshape(sensed.shape + normal.shape[2:]), bound.reshape(
            sensed.shape + bound.shape[2:])
    path = braking_trajectory(c, v, limits)                        # (B, N, K+2, 3)
    either = sensed | np.swapaxes(sensed, 1, 2)
    b, i, j = np.nonzero(either & (np.arange(c.shape[1])[:, None]
                                   < np.arange(c.shape[1])[None, :]))
    # each pair once, from its lower-numbered UAV i: the closest points of two parallel
    # segments are not unique, and both UAVs must find the same plane
    x, y = segment_distance(path[b, i, :-1], path[b, i, 1:], path[b, j, :-1],
                            path[b, j, 1:])                        # (M, K+1, 3)
    gap = y - x
    size = np.linalg.norm(gap, axis=-1)
    touch = (size <= 1e-12)[..., None]
    centres = np.broadcast_to((c[b, j] - c[b, i])[:, None], gap.shape)
    normal = _unit(np.where(touch, centres, gap))
    floor = SPLIT * limits.v_max
    own = np.maximum(np.einsum("mi,mki->mk", v[b, i], normal), 0.0) + floor
    other = np.maximum(-np.einsum("mi,mki->mk", v[b, j], normal), 0.0) + floor
    slack = size - clearance - 2 * ROUNDING
    out_n = np.zeros(sensed.shape + gap.shape[1:])
    out_b = np.zeros(sensed.shape + gap.shape[1:2])
    out_n[b, i, j], out_n[b, j, i] = normal, -normal
    out_b[b, i, j] = np.sum(normal * x, axis=-1) + ROUNDING + own / (own + other) * slack
    out_b[b, j, i] = np.sum(-normal * y, axis=-1) + ROUNDING + other / (own + other) * slack
    return np.where(sensed[..., None, None], out_n, 0.0), np.where(sensed[..., None], out_b, 0.0)


def compiled_planes(c: np.ndarray, v: np.ndarray, sensed: np.ndarray, row: np.ndarray,
                    count: int, clearance: float, limits: Limits
                    ) -> tuple[np.ndarray, np.ndarray]:
    """pair_planes by safety.compiled.pair_planes_rows, UAV (b, i)'s planes in row
    row[b, i] of `count` rows: normal (count, N, K+1, 3), bound (count, N, K+1)."""
    from .compiled import pair_planes_rows
    return pair_planes_rows(np.ascontiguousarray(c, dtype=float),
                            np.ascontiguousarray(v, dtype=float),
                            np.ascontiguousarray(sensed, dtype=bool), row, count,
                            float(clearance), limits.dt, limits.v_max, limits.a_max,
                            braking_steps(limits), SPLIT, ROUNDING)


class Verdict(NamedTuple):
    """Which candidates (C, R) meet each group of conditions."""

    wall: np.ndarray
    obstacle: np.ndarray
    pair: np.ndarray

    @property
    def all(self) -> np.ndarray:
        return self.wall & self.obstacle & self.pair


def _inside(local: Local, points: np.ndarray, margin: float) -> np.ndarray:
    where = measure(local, points)
    return where.inside & (where.wall <= -margin)


def kernel_state(state: State, limits: Limits, margin: float) -> tuple:
    """The arguments after the candidates that safety.compiled's check kernels take."""
    h, t = state.here, state.there
    return (h.kind, h.anchor, h.rotation, h.radius, h.length, h.major, h.mu, h.exit_center,
            h.exit_normal, t.kind, t.anchor, t.rotation, t.radius, t.length, t.major, t.mu,
            t.exit_center, t.exit_normal, state.has_next, state.here_last, state.there_last,
            state.normal, state.bound, state.obstacle, state.obstacle_velocity,
            state.clearance, limits.dt, limits.v_max, limits.a_max, margin,
            braking_steps(limits), RAY)


def check(state: State, accel: np.ndarray, limits: Limits, margin: float,
          backend: str = "numpy") -> Verdict:
    """The exact check of candidate accelerations accel (C, R, 3) of the rows of `state`:
    the step each gives (the batch's integrator) and its new braking path, against the
    walls (with the disc transitions), the sensed obstacles and the pairs' planes (step m
    of the new motion against the plane of braking step m).
    backend "numba": the same, compiled row by row (safety.compiled)."""
    if backend == "numba":
        from .compiled import check_rows
        return Verdict(*check_rows(state.c, state.v, np.ascontiguousarray(accel, dtype=float),
                                   *kernel_state(state, limits, margin), False))
    c1, v1 = integrate(state.c, state.v, accel, limits)
    s = braking_distances(np.linalg.norm(v1, axis=-1), limits)          # (C, R, K+1)
    points = c1[None] + np.moveaxis(s, -1, 0)[..., None] * _unit(v1)[None]
    starts = np.concatenate([np.broadcast_to(state.c, (1,) + c1.shape), points[:-1]])
    here, there = state.here, state.there
    in_here = _inside(here, points, margin)
    in_there = _inside(there, points, margin)
    cross_here = segment_crosses_disc(starts, points, here.exit_center, here.exit_normal,
                                      here.radius - margin)
    cross_there = segment_crosses_disc(starts, points, there.exit_center, there.exit_normal,
                                       there.radius - margin)
    moved = np.zeros(c1.shape[:-1], dtype=bool)        # now in the next corridor
    done = np.zeros_like(moved)                        # arrived: nothing more to check
    ok = np.ones_like(moved)
    for k in range(points.shape[0]):
        arrive_here = ~moved & cross_here[k] & state.here_last
        enter = ~moved & cross_here[k] & ~state.here_last & state.has_next
        arrive_there = (moved | enter) & cross_there[k] & state.there_last & state.has_next
        now_there = moved | enter
        fine = np.where(now_there, in_there[k] | arrive_there, in_here[k] | arrive_here)
        ok &= done | fine
        done |= arrive_here | arrive_there
        moved = now_there
    stop = points[-1]
    # step m of the new motion (the step itself, then the new braking steps) runs along
    # starts[m]-points[m]: it keeps to the side of the pair's plane of braking step m
    side = np.maximum(np.einsum("rpmi,mcri->crpm", state.normal, starts),
                      np.einsum("rpmi,mcri->crpm", state.normal, points))
    pair = np.all(side <= state.bound[None], axis=(-2, -1))
    obstacle = np.ones_like(ok)
    if state.obstacle.shape[1]:
        dt = limits.dt
        o, w = state.obstacle[None], state.obstacle_velocity[None]        # (1, R, M, 3)
        o1 = o + w * dt
        left = np.ceil(np.linalg.norm(v1, axis=-1) / (limits.a_max * dt) - 1e-9)
        x, y = segment_distance(state.c[None, :, None], c1[:, :, None], o, o1)
        swept = np.linalg.norm(x - y, axis=-1)
        x, y = segment_distance(c1[:, :, None], stop[:, :, None], o1,
                                o1 + w * ((left[..., None, None] + 1.0) * dt))
        ahead = np.linalg.norm(x - y, axis=-1)
        ray = point_segment_distance(stop[:, :, None], o1, o1 + w * RAY)
        near = np.minimum(np.minimum(swept, ahead), ray)
        obstacle = np.all(near >= state.clearance[None], axis=-1)
    return Verdict(ok, obstacle, pair)


def certified(state: State, accel: np.ndarray, limits: Limits, margin: float,
              backend: str = "numpy") -> np.ndarray:
    """(C, R) whether candidates accel (C, R, 3) pass the whole check (check(...).all; the
    compiled check stops at a candidate's first failed group)."""
    if backend == "numba":
        from .compiled import check_rows
        wall, obstacle, pair = check_rows(state.c, state.v,
                                          np.ascontiguousarray(accel, dtype=float),
                                          *kernel_state(state, limits, margin), True)
        return wall & obstacle & pair
    return check(state, accel, limits, margin).all
