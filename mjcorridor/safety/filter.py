"""The safety filter (CBF form and RTA form) and a wrapper that flies any policy with it.

Both read the batch only through its public, read-only state (positions, velocities,
status, corridor_index / current_corridor, own_paths, packed_routes, obstacle_positions,
obstacle_velocities, config) and act on each UAV's world-frame acceleration; what reaches
the batch are actions again (``kinematics.acceleration_to_action``).
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np

from .. import names
from ..config import EnvConfig, Limits, SafetyConfig
from ..kinematics import acceleration_to_action, action_to_acceleration
from ..routes import Local
from .barriers import (
    OBSTACLE,
    PAIR,
    UNUSED,
    WALL,
    Barrier,
    Rows,
    entry_barrier,
    half_space,
    nearest,
    relative_barrier,
    wall_barrier,
)
from .certificate import State, brake, certified, check, compiled_planes, kernel_state, pair_planes
from .qp import TOLERANCE, project, violation

FLYING = names.FLYING


class CorridorBatch(Protocol):
    """What the filter reads of a ``mjcorridor.CorridorBatch``: its read-only accessors
    (the filter is flown inside the batch's step, so it names the interface, not the
    class: imports flow one way)."""

    config: EnvConfig
    backend: str
    num_worlds: int
    num_uavs: int
    status: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    corridor_index: np.ndarray
    current_corridor: np.ndarray
    packed_routes: object
    own_paths: object
    obstacle_positions: np.ndarray
    obstacle_velocities: np.ndarray

    def check_actions(self, actions: np.ndarray) -> np.ndarray: ...

CHANGED = 1e-6
"""An action counts as changed when its acceleration moved by more than this x a_max."""


class SafetyResult(NamedTuple):
    """What the filter returns, per UAV (B, N): actions (B, N, 3) in [0, 1]; changed (the
    acceleration moved by more than CHANGED a_max); correction |a_safe - a_nominal| (in
    acceleration units); infeasible (not every constraint could be met: the UAV's state is
    outside the certified safe set, no candidate, not even the brake, passed the
    certificate, and the one flown keeps the walls, then the obstacles, then the pairs;
    docs/safety.md); recovering (RTA form: the recovery controller flew it; always False
    in the CBF form); fallback (no candidate closer to the wanted
    action was certified: the brake, the recovery action, was flown)."""

    actions: np.ndarray
    changed: np.ndarray
    correction: np.ndarray
    infeasible: np.ndarray
    recovering: np.ndarray
    fallback: np.ndarray


def _next_corridor(batch: CorridorBatch) -> tuple[np.ndarray, np.ndarray]:
    """(B, N) number of each UAV's next corridor (its own path's on a network) and whether
    it has one."""
    index, current = batch.corridor_index, batch.current_corridor
    paths = batch.own_paths
    if paths is None:
        has = index + 1 < batch.packed_routes.num_corridors
        return np.where(has, current + 1, current), has
    has = index + 1 < paths.length
    step = np.minimum(index + 1, paths.corridors.shape[-1] - 1)
    following = np.take_along_axis(paths.corridors, step[..., None], axis=-1)[..., 0]
    return np.where(has, following, current), has


def _entry(packed, corridor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(B, N, 3) entry-disc centre and normal of each UAV's corridor `corridor` (B, N)."""
    rows = np.arange(corridor.shape[0])[:, None]
    return packed.entry_center[rows, corridor], packed.entry_normal[rows, corridor]


def barrier_rows(batch: CorridorBatch, safety: SafetyConfig) -> Rows:
    """All barrier half-spaces of every UAV of the batch's current state: wall, next wall
    (within a step of the exit disc, when there is a next corridor), entry plane, the
    `max_obstacles` nearest obstacles and the `max_pairs` nearest flying UAVs within the
    sensing radius (what the UAV observes). The batch's backend "numba" computes the same
    rows compiled, UAV by UAV (safety.compiled)."""
    cfg = batch.config
    lim = cfg.limits
    p, v = np.asarray(batch.positions), np.asarray(batch.velocities)
    flying = batch.status == FLYING
    packed = batch.packed_routes
    here = packed.local(batch.current_corridor)
    following, has_next = _next_corridor(batch)
    there = packed.local(following)
    if batch.backend == "numba":
        sel = np.flatnonzero(flying)
        flat = [Local(*(f.reshape(-1, *f.shape[2:])[sel] for f in loc)) for loc in (here, there)]
        rows = _compiled_rows(batch, safety, sel, *flat, has_next.ravel()[sel])
        g = np.zeros(flying.shape + rows.g.shape[1:])
        h = np.full(flying.shape + rows.h.shape[1:], UNUSED)
        g.reshape(-1, *g.shape[2:])[sel], h.reshape(-1, h.shape[-1])[sel] = rows.g, rows.h
        return Rows(g, h, rows.group)
    ahead = np.einsum("...i,...i->...", here.exit_normal, p + v * lim.dt - here.exit_center)
    near_exit = flying & has_next & (ahead > -lim.v_max * lim.dt)
    args = (lim.dt, safety.margin, lim.a_max, safety.brake)
    bars: list[tuple[Barrier, int]] = [
        (wall_barrier(here, p, v, *args, flying), WALL),
        (wall_barrier(there, p, v, *args, near_exit), WALL),
        (entry_barrier(*_entry(packed, batch.current_corridor), p, v, *args, flying), WALL)]
    radius = cfg.observation.sensing_radius
    obs_p = np.asarray(batch.obstacle_positions)
    if obs_p.shape[1] and safety.max_obstacles:
        obs_v = np.asarray(batch.obstacle_velocities)
        valid = np.broadcast_to(flying[..., None], flying.shape + obs_p.shape[1:2])
        pick, real = nearest(p, obs_p, valid, radius, safety.max_obstacles)
        rows = np.arange(p.shape[0])[:, None, None]
        bar = relative_barrier(p[:, :, None], v[:, :, None], obs_p[rows, pick],
                               obs_v[rows, pick], lim.d_safe + cfg.obstacles.radius
                               + safety.margin, lim.dt, lim.a_max, safety.brake, 1.0, real)
        bars += [(Barrier(*(f[:, :, j] if isinstance(f, np.ndarray) else f for f in bar)),
                  OBSTACLE) for j in range(pick.shape[-1])]
    n = p.shape[1]
    if n > 1 and safety.max_pairs:
        valid = flying[:, :, None] & flying[:, None, :] & ~np.eye(n, dtype=bool)
        pick, real = nearest(p, p, valid, radius, safety.max_pairs)
        rows = np.arange(p.shape[0])[:, None, None]
        bar = relative_barrier(p[:, :, None], v[:, :, None], p[rows, pick], v[rows, pick],
                               lim.d_safe + safety.margin, lim.dt, lim.a_max, safety.brake,
                               0.5, real)
        bars += [(Barrier(*(f[:, :, j] if isinstance(f, np.ndarray) else f for f in bar)),
                  PAIR) for j in range(pick.shape[-1])]
    parts = [half_space(bar, lim.dt, safety.gamma) for bar, _ in bars]
    return Rows(np.stack([g for g, _ in parts], axis=2), np.stack([h for _, h in parts], axis=2),
                np.array([group for _, group in bars]))


def _compiled_rows(batch: CorridorBatch, safety: SafetyConfig, uavs: np.ndarray, here: Local,
                   there: Local, has_next: np.ndarray) -> Rows:
    """barrier_rows of the flying UAVs `uavs` (flat indices into (B, N); their corridors and
    has_next as rows) by safety.compiled.barrier_rows_kernel: g (R, K, 3), h (R, K)."""
    from .compiled import barrier_rows_kernel
    cfg = batch.config
    lim = cfg.limits
    p = np.ascontiguousarray(batch.positions, dtype=float)
    obs_p = np.ascontiguousarray(batch.obstacle_positions, dtype=float)
    n_obs = min(safety.max_obstacles, obs_p.shape[1])
    n_pairs = min(safety.max_pairs, p.shape[1]) if p.shape[1] > 1 else 0
    packed = batch.packed_routes
    world, corridor = uavs // p.shape[1], batch.current_corridor.ravel()[uavs]
    g, h = barrier_rows_kernel(
        p, np.ascontiguousarray(batch.velocities, dtype=float), batch.status == FLYING, uavs,
        here.kind, here.anchor, here.rotation, here.radius, here.major, here.exit_center,
        here.exit_normal, there.kind, there.anchor, there.rotation, there.radius, there.major,
        has_next, packed.entry_center[world, corridor], packed.entry_normal[world, corridor],
        obs_p, np.ascontiguousarray(batch.obstacle_velocities, dtype=float), n_obs, n_pairs,
        lim.d_safe + cfg.obstacles.radius + safety.margin, lim.d_safe + safety.margin,
        cfg.observation.sensing_radius, lim.dt, lim.v_max, safety.margin, lim.a_max,
        safety.brake, safety.gamma, UNUSED)
    return Rows(g, h, np.array([WALL] * 3 + [OBSTACLE] * n_obs + [PAIR] * n_pairs))


def solve(a_nom: np.ndarray, rows: Rows, v: np.ndarray, safety: SafetyConfig, a_max: float,
          v_max: float, dt: float, backend: str = "numpy") -> tuple[np.ndarray, np.ndarray]:
    """Safe accelerations of flat rows (R, 3) (rows.g (R, K, 3), rows.h (R, K)) and which rows
    were infeasible. A row whose nominal acceleration meets every constraint is returned
    as it is; the others get the QP's minimiser; where that fails, pairs are dropped, then
    obstacles (the walls and the bounds are kept to the end), and the last attempt's
    result, inside |a| <= a_max, is flown."""
    out = a_nom.copy()
    todo = violation(a_nom, rows.g, rows.h, v, a_max, v_max, dt) > 0.0
    infeasible = np.zeros(len(a_nom), dtype=bool)
    h = rows.h.copy()
    for dropped in (None, PAIR, OBSTACLE):
        if dropped is not None:
            h[:, rows.group == dropped] = UNUSED
        idx = np.flatnonzero(todo)
        if not len(idx):
            break
        a = project(a_nom[idx], rows.g[idx], h[idx] - 0.1 * TOLERANCE, v[idx], a_max, v_max,
                    dt, safety.iterations, backend)
        ok = violation(a, rows.g[idx], h[idx], v[idx], a_max, v_max, dt) <= TOLERANCE
        out[idx] = a
        todo[idx[ok]] = False
        infeasible[idx[~ok]] = True
    norm = np.linalg.norm(out, axis=-1, keepdims=True)
    return out * np.minimum(1.0, a_max / np.maximum(norm, 1e-300)), infeasible


def _last_index(batch: CorridorBatch) -> np.ndarray:
    """(B, N) the corridor index (position on the own path, on a network) of each UAV's final
    corridor."""
    paths = batch.own_paths
    if paths is None:
        return np.full(batch.corridor_index.shape, batch.packed_routes.num_corridors - 1)
    return np.asarray(paths.length) - 1


def certified_state(batch: CorridorBatch, safety: SafetyConfig) -> tuple[State, np.ndarray]:
    """What the certificate (certificate.check) needs of the batch's flying UAVs, as flat
    rows, and their flat indices into (B, N). Each UAV uses what it senses: the flying UAVs
    and obstacles within the sensing radius, its own corridor and the next one."""
    cfg = batch.config
    lim = cfg.limits
    p, v = np.asarray(batch.positions), np.asarray(batch.velocities)
    flying = batch.status == FLYING
    sel = np.flatnonzero(flying)
    packed = batch.packed_routes
    following, has_next = _next_corridor(batch)
    last = _last_index(batch)
    index = batch.corridor_index
    world = sel // flying.shape[1]

    def flat(a: np.ndarray) -> np.ndarray:
        return a.reshape(a.shape[0] * a.shape[1], *a.shape[2:])[sel]

    def gathered(corridor: np.ndarray) -> Local:
        return packed.local_at(world, flat(corridor))

    radius = cfg.observation.sensing_radius
    if batch.backend == "numba":
        from .compiled import sensed_pairs
        row = np.full(flying.shape, -1)
        row.ravel()[sel] = np.arange(len(sel))
        normal, bound = compiled_planes(p, v, sensed_pairs(p, flying, radius), row, len(sel),
                                        lim.d_safe + safety.margin, lim)
    else:
        n = p.shape[1]
        near = np.linalg.norm(p[:, :, None] - p[:, None], axis=-1) <= radius
        sensed = near & flying[:, :, None] & flying[:, None, :] & ~np.eye(n, dtype=bool)
        normal, bound = map(flat, pair_planes(p, v, sensed, lim.d_safe + safety.margin, lim))
    c = flat(p)
    obs_p = np.asarray(batch.obstacle_positions)[world]
    seen = np.linalg.norm(obs_p - c[:, None], axis=-1) <= radius
    clearance = np.where(seen, lim.d_safe + cfg.obstacles.radius + safety.margin, -np.inf)
    state = State(c, flat(v), gathered(batch.current_corridor), gathered(following),
                  flat(has_next), flat(index == last), flat(index + 1 == last), normal, bound,
                  obs_p, np.asarray(batch.obstacle_velocities)[world], clearance)
    return state, sel


def safe_set(batch: CorridorBatch, safety: SafetyConfig | None = None) -> np.ndarray:
    """(B, N) which flying UAVs are in the certified safe set (docs/safety.md): braking
    from now on passes the certificate (its step and braking path are the UAV's present
    braking path). False for UAVs that do not fly."""
    safety = batch.config.safety if safety is None else safety
    state, sel = certified_state(batch, safety)
    inside = np.zeros(batch.status.shape, dtype=bool)
    lim = batch.config.limits
    inside.ravel()[sel] = certified(state, brake(state.v, lim)[None], lim, safety.margin,
                                    batch.backend)[0]
    return inside


BLENDS = (0.75, 0.5, 0.25)
"""Shares of the wanted acceleration mixed with the brake's in the candidates (the QP's
answer is mixed half and half)."""
PENALTY = 1e6
"""Cost of each priority tier missed (walls, then obstacles, then pairs) when choosing; a
brake that leaves the UAV at rest (|v| <= a_max dt) costs half of it more, so that it is
flown only when no other candidate of its tier is: at rest the brake (0) is closer to an
outward action than any move along the flow, and a UAV it holds at rest stays there."""


def along_flow(state: State, wanted: np.ndarray, limits: Limits
               ) -> tuple[np.ndarray, np.ndarray]:
    """Two candidates per row (R, 3) that keep the wanted acceleration's progress: its
    component along the flow direction of the UAV's corridor (the cylinder's axis, the
    torus' tangent at the UAV), and that plus a pull toward the centre line (a_max x the
    distance from it / the tube radius: a_max at the wall, 0 on the line), clipped to
    a_max. At rest on the wall's margin with an outward wanted action the blends are
    multiples of it and refused, and the brake (0) holds the UAV at rest: these move it on
    (choose flies them before a brake that halts)."""
    here = state.here
    flow = _flow(here, state.c)
    along = np.einsum("...i,...i->...", flow, wanted)[..., None] * flow
    wall = wall_barrier(here, state.c, np.zeros_like(state.c), limits.dt, 0.0, limits.a_max,
                        1.0, np.ones(len(state.c), dtype=bool))
    pull = -(limits.a_max * (here.radius - wall.gap0) / here.radius)[..., None] * wall.n
    both = along + pull
    norm = np.linalg.norm(both, axis=-1, keepdims=True)
    return along, both * np.minimum(1.0, limits.a_max / np.maximum(norm, 1e-300))


def choose(state: State, wanted: np.ndarray, qp: np.ndarray, limits: Limits,
           margin: float, backend: str = "numpy") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For rows whose wanted acceleration (R, 3) is not certified: the certified candidate
    closest to it among the QP's answer `qp`, blends of both with the brake, the wanted
    action's along-flow part with and without a pull to the centre line (along_flow), and
    the brake (certificate.brake), the brake last where it would leave the UAV at rest
    (PENALTY); where none is certified (the state is outside the safe set), the one that
    keeps the walls, then the obstacles, then the pairs, and the brake where none keeps
    the walls. Returns the accelerations, infeasible (none certified) and fallback (the
    brake flown)."""
    stop = brake(state.v, limits)
    cands = np.stack([qp, *(stop + s * (qp - stop) for s in BLENDS[1:2]),
                      *(stop + s * (wanted - stop) for s in BLENDS),
                      *along_flow(state, wanted, limits), stop])
    halts = np.linalg.norm(state.v, axis=-1) <= limits.a_max * limits.dt
    dist = np.linalg.norm(cands - wanted[None], axis=-1)
    rows = np.arange(len(wanted))
    if backend == "numba":
        from .compiled import choose_rows
        pick, best = choose_rows(cands, dist, halts, PENALTY, state.c, state.v,
                                 *kernel_state(state, limits, margin))
        return cands[pick, rows], best > 0, pick == len(cands) - 1
    verdict = check(state, cands, limits, margin, backend)
    tier = np.where(verdict.all, 0, np.where(verdict.wall & verdict.obstacle, 1,
                                             np.where(verdict.wall, 2, 3)))
    last = (np.arange(len(cands)) == len(cands) - 1)[:, None]
    cost = (tier + 0.5 * (last & halts)) * PENALTY + dist
    pick = np.argmin(cost, axis=0)
    best = tier[pick, rows]
    pick = np.where(best == 3, len(cands) - 1, pick)
    return cands[pick, rows], best > 0, pick == len(cands) - 1


class SafetyFilter:
    """The runtime-assurance layer of ``config.safety`` (a SafetyConfig) for one batch.

    mode "cbf": every flying UAV's commanded acceleration is kept when the certificate
    (``certificate.check``: the step and the braking path after it, against walls, discs,
    obstacles and pairs) passes it; otherwise it is replaced by the closest certified one
    among the QP's minimiser (``barrier_rows``, ``qp.project``), blends with the brake, its
    along-flow part with and without a pull to the centre line (``along_flow``) and the
    brake itself, which is certified from every state of the safe set (docs/safety.md).
    mode "rta" (ASTM F3269 pattern): a monitor trips on an uncertified nominal action or a
    predicted loss of separation or wall crossing within ``horizon`` steps at constant
    velocity; a tripped UAV is flown by the recovery controller (brake to a slow speed and
    re-centre; behind a neighbour near it, stop), itself passed through the same
    certificate, until the monitor has been clear for ``hold`` steps.
    mode "none": actions pass unchanged. The batch calls ``reset(worlds)`` when it resets
    worlds (RTA keeps a per-UAV switch state; a new flight starts in the policy's hands).
    """

    def __init__(self, config: EnvConfig | SafetyConfig | None = None):
        if isinstance(config, EnvConfig):
            config = config.safety
        if config is None:
            config = SafetyConfig(mode="cbf")
        if not isinstance(config, SafetyConfig):
            raise TypeError(f"SafetyFilter takes an EnvConfig or a SafetyConfig, got "
                            f"{type(config).__name__}")
        self.config = config
        self._hold: np.ndarray | None = None

    def reset(self, worlds: np.ndarray | None = None) -> None:
        """Forget the RTA switch state of `worlds` (all when None): their UAVs are back with
        their policy."""
        if worlds is None or self._hold is None:
            self._hold = None
            return
        worlds = np.asarray(worlds)
        if worlds.ndim != 1 or not np.issubdtype(worlds.dtype, np.integer):
            raise ValueError(f"SafetyFilter.reset: worlds must be a 1-d array of world "
                             f"indices, got {worlds!r}")
        self._hold[worlds] = 0

    def __call__(self, batch: CorridorBatch, actions: np.ndarray) -> SafetyResult:
        """Safe actions for the batch's current state and `actions` (B, N, 3) in [0, 1]
        (checked as ``batch.step`` checks them: a bad one raises and changes nothing)."""
        actions = batch.check_actions(actions)
        lim = batch.config.limits
        shape = actions.shape[:2]
        flying = batch.status == FLYING
        none = np.zeros(shape, dtype=bool)
        if self.config.mode == "none":
            return SafetyResult(actions.copy(), none, np.zeros(shape), none, none, none)
        local = batch.packed_routes.local(batch.current_corridor)
        clean = np.where(flying[..., None], actions, 0.0)
        a_nom = np.einsum("...ji,...j->...i", local.rotation,
                          action_to_acceleration(clean, lim.a_max))
        state, sel = certified_state(batch, self.config)
        margin = self.config.margin
        nominal = a_nom.reshape(-1, 3)[sel]
        backend = batch.backend
        passed = certified(state, nominal[None], lim, margin, backend)[0]
        recovering = none
        wanted = nominal
        if self.config.mode == "rta":
            ok = none.copy()
            ok.ravel()[sel] = passed
            recovering = self._switch(batch, a_nom, ~ok, local, flying)
            rec = recovery(batch, local).reshape(-1, 3)[sel]
            back = recovering.ravel()[sel]
            wanted = np.where(back[:, None], rec, nominal)
            passed = np.where(back, certified(state, rec[None], lim, margin, backend)[0],
                              passed)
        safe = wanted.copy()
        infeasible, fallback = none.copy(), none.copy()
        bad = np.flatnonzero(~passed)
        if len(bad):
            at, sub = sel[bad], state.rows(bad)
            if backend == "numba":
                rows = _compiled_rows(batch, self.config, at, sub.here, sub.there,
                                      sub.has_next)
            else:
                rows = barrier_rows(batch, self.config)
                rows = Rows(rows.g.reshape(-1, *rows.g.shape[2:])[at],
                            rows.h.reshape(-1, rows.h.shape[-1])[at], rows.group)
            qp = project(wanted[bad], rows.g, rows.h - 0.1 * TOLERANCE, sub.v, lim.a_max,
                         lim.v_max, lim.dt, self.config.iterations, backend)
            safe[bad], worst, brake_flown = choose(sub, wanted[bad], qp, lim, margin, backend)
            infeasible.ravel()[at] = worst
            fallback.ravel()[at] = brake_flown
        accel = a_nom.copy()
        accel.reshape(-1, 3)[sel] = safe
        correction = np.linalg.norm(accel - a_nom, axis=-1)
        changed = correction > CHANGED * lim.a_max
        std = np.einsum("...ij,...j->...i", local.rotation, accel)
        out = np.where(changed[..., None], acceleration_to_action(std, lim.a_max), actions)
        return SafetyResult(out, changed, np.where(changed, correction, 0.0), infeasible,
                            recovering, fallback)

    def _switch(self, batch: CorridorBatch, a_nom: np.ndarray, uncertified: np.ndarray,
                local: Local, flying: np.ndarray) -> np.ndarray:
        """The RTA switch: which UAVs the recovery controller flies this step."""
        cfg = self.config
        trip = flying & (uncertified | predicted_loss(batch, a_nom, local, cfg))
        if self._hold is None or self._hold.shape != flying.shape:
            self._hold = np.zeros(flying.shape, dtype=np.int64)
        self._hold = np.where(trip, cfg.hold, np.maximum(self._hold - 1, 0))
        self._hold[~flying] = 0
        return self._hold > 0


def _ahead_positions(batch: CorridorBatch, a_nom: np.ndarray, steps: int) -> np.ndarray:
    """(H+1, B, N, 3): positions after the nominal step, then at constant velocity."""
    lim = batch.config.limits
    p, v = np.asarray(batch.positions), np.asarray(batch.velocities)
    v1 = v + a_nom * lim.dt
    p1 = p + 0.5 * (v + v1) * lim.dt
    k = np.arange(steps + 1, dtype=float)[:, None, None, None]
    return p1 + k * v1 * lim.dt


def predicted_loss(batch: CorridorBatch, a_nom: np.ndarray, local: Local,
                   safety: SafetyConfig) -> np.ndarray:
    """(B, N) the RTA monitor: within `horizon` steps of the nominal action and then constant
    velocity, a flying pair comes closer than d_safe + margin, an obstacle (at its velocity)
    closer than d_safe + radius + margin, or the UAV's point leaves its current tube by the
    margin (cylinder or torus centre circle, ignoring the end planes)."""
    cfg = batch.config
    lim = cfg.limits
    path = _ahead_positions(batch, a_nom, safety.horizon)
    flying = batch.status == FLYING
    n = flying.shape[1]
    pair_ok = flying[:, :, None] & flying[:, None, :] & ~np.eye(n, dtype=bool)
    gaps = np.linalg.norm(path[:, :, :, None] - path[:, :, None, :], axis=-1).min(axis=0)
    loss = (pair_ok & (gaps < lim.d_safe + safety.margin)).any(axis=2)
    obs = np.asarray(batch.obstacle_positions)
    if obs.shape[1]:
        k = np.arange(1, safety.horizon + 2, dtype=float)[:, None, None, None]
        moved = obs[None] + k * np.asarray(batch.obstacle_velocities)[None] * lim.dt
        near = np.linalg.norm(path[:, :, :, None] - moved[:, :, None], axis=-1).min(axis=0)
        loss |= (near < lim.d_safe + cfg.obstacles.radius + safety.margin).any(axis=2)
    wall = np.stack([wall_barrier(local, q, np.zeros_like(q), lim.dt, safety.margin,
                                  lim.a_max, safety.brake, flying).gap0 for q in path])
    return flying & (loss | (wall.min(axis=0) < 0.0))


def recovery(batch: CorridorBatch, local: Local) -> np.ndarray:
    """(B, N, 3) the recovery controller's world-frame acceleration: steer the cross-section
    offset and its rate to zero and the speed along the flow to v_max / 3, or to 0 behind
    a flying neighbour that is ahead along the flow within 2 d_safe of lateral and 3 d_safe
    of longitudinal distance (the one behind yields at a merge); clipped to a_max."""
    lim = batch.config.limits
    p, v = np.asarray(batch.positions), np.asarray(batch.velocities)
    wall = wall_barrier(local, p, np.zeros_like(p), lim.dt, 0.0, lim.a_max, 1.0,
                        batch.status == FLYING)
    offset = (local.radius - wall.gap0)[..., None] * wall.n        # from the centre line
    flow = _flow(local, p)
    along = np.einsum("...i,...i->...", flow, v)
    lateral_v = v - along[..., None] * flow
    rel = p[:, None, :, :] - p[:, :, None, :]                      # [b, i, j] = p_j - p_i
    ahead = np.einsum("bni,bnji->bnj", flow, rel)
    side = np.linalg.norm(rel - ahead[..., None] * flow[:, :, None], axis=-1)
    flying = batch.status == FLYING
    blocked = (flying[:, None, :] & (ahead > 0) & (ahead < 3 * lim.d_safe)
               & (side < 2 * lim.d_safe)).any(axis=2)
    target = np.where(blocked, 0.0, lim.v_max / 3.0)
    a = -0.3 * offset - 0.8 * lateral_v + ((target - along) / lim.dt)[..., None] * flow
    norm = np.linalg.norm(a, axis=-1, keepdims=True)
    return a * np.minimum(1.0, lim.a_max / np.maximum(norm, 1e-300))


def _flow(local: Local, p: np.ndarray) -> np.ndarray:
    """(B, N, 3) unit flow direction at p: the cylinder axis, or the torus tangent
    (counter-clockwise about its axis)."""
    q = np.einsum("...ij,...j->...i", local.rotation, p - local.anchor)
    rho = np.maximum(np.hypot(q[..., 0], q[..., 1]), 1e-12)
    tangent = np.stack([-q[..., 1] / rho, q[..., 0] / rho, np.zeros_like(rho)], axis=-1)
    axis = np.zeros_like(q)
    axis[..., 2] = 1.0
    std = np.where((local.kind == 1)[..., None], tangent, axis)
    return np.einsum("...ji,...j->...i", local.rotation, std)


class SafePolicy:
    """Any policy (anything with ``act(obs, deterministic)``) flown through a SafetyFilter
    on one batch: ``act`` takes the batch's whole observation (leading dims (B, N)) and
    returns the safe actions; ``last`` holds the latest SafetyResult."""

    def __init__(self, policy, batch: CorridorBatch, safety: SafetyConfig | None = None):
        if not callable(getattr(policy, "act", None)):
            raise TypeError(f"policy must have act(obs, deterministic), got "
                            f"{type(policy).__name__}")
        if not all(hasattr(type(batch), name) for name in ("check_actions", "packed_routes",
                                                            "status", "velocities")):
            raise TypeError(f"batch must be a CorridorBatch, got {type(batch).__name__}")
        self.policy, self.batch = policy, batch
        self.filter = SafetyFilter(batch.config if safety is None else safety)
        self.last: SafetyResult | None = None

    def act(self, obs: dict[str, np.ndarray], deterministic: bool = True) -> np.ndarray:
        shape = (self.batch.num_worlds, self.batch.num_uavs)
        lead = np.shape(obs.get("self"))[:2] if isinstance(obs, dict) else None
        if lead != shape:
            raise ValueError(f"SafePolicy.act needs the batch's whole observation, leading "
                             f"dims {shape}, got {lead}")
        self.last = self.filter(self.batch, self.policy.act(obs, deterministic=deterministic))
        return self.last.actions
