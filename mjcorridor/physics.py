"""MuJoCo backend of CorridorBatch (docs/design.md section 6): UAVs as free bodies pushed by forces.

One MjModel holds the N UAVs of a world: a free body each with a sphere geom of radius
d_safe/2 and mass m, gravity compensated, and three force actuators along world x, y, z.
The actuators drive the free joint's translational dofs (joint transmission, gear a unit
axis), which MuJoCo expresses in the world frame: the same force at the centre of mass as a
site transmission with a world reference site, without a Jacobian per actuator per
evaluation (27% less time per RK4 step, measured). The corridors are not in the model:
breaches are measured analytically on the returned substep path by ``events.detect``.

The B worlds are stepped with ``mujoco.rollout`` (a C++ thread pool, GIL released): the
world states live in one ``(B, nstate)`` array of mjSTATE_FULLPHYSICS vectors, each thread
has its own MjData. One call runs all S substeps of all worlds and returns every substep's
state and sensor values.

UAV-UAV contacts are detect-only: geom margin = -d_safe and gap = d_safe make MuJoCo 4 report
a contact exactly when two spheres overlap (margin + gap = 0: centres closer than d_safe)
and mark it as lying in the gap (exclude = 1; its includemargin, -2 d_safe, is below the
deepest overlap of two spheres of radius d_safe/2, -d_safe), so it never reaches the
constraint solver and pushes nobody (measured: nefc = 0). A contact sensor per UAV pair
counts them at every substep.

Obstacles (``EnvConfig.obstacles``, M = static + mobile per world): one mocap body
``obstacle_j`` each with a sphere geom of the obstacle radius (POINT_RADIUS for points),
static ones too, since their jitter moves them and every world has its own. ``advance``
takes the obstacle path of ``obstacles.advance`` (the one kinematic mode uses) and puts
path[s] into the mocap positions of substep s (``mujoco.rollout`` control spec
mjSTATE_CTRL | mjSTATE_MOCAP_POS), so both modes see the same obstacle motion. The
obstacle geoms collide with nothing by type (contype = conaffinity = 0); an explicit
contact pair per UAV and obstacle detects them instead. For such a pair MuJoCo 4 reports a
contact when the surface distance is below margin + gap and excludes it from the solver
unless it is below margin (measured: includemargin = margin). With margin =
-(d_safe/2 + geom radius + d_safe), below the deepest overlap of the two spheres,
and gap = 2 d_safe + ObstacleConfig.radius, the pair reports a contact exactly when the
centres are closer than d_safe + ObstacleConfig.radius (the threshold of
``obstacles.obstacle_hits``) and never pushes (nefc = 0). A contact sensor per pair counts
them. Ended UAVs are parked PARK_DEPTH below the origin, far from every obstacle (mobile
ones stay in the box of their route enlarged by ObstacleConfig.margin). Cost: MuJoCo
computes the obstacle bodies in every RK4 stage; 4 + 3 obstacles add about a third to the
rollout time of 5 UAVs (measured: mocap bodies 18%, pairs 9%, sensors 5%). Without
obstacles the model, the control vector and the rollout call are as before.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import weakref

import mujoco
import numpy as np
from mujoco import rollout

from . import names
from .config import EnvConfig, Limits, ObstacleConfig, PhysicsConfig
from .geometry import FloatArray
from .kinematics import commanded_acceleration

INTEGRATORS = {
    "Euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "RK4": mujoco.mjtIntegrator.mjINT_RK4,
}
AXES = "xyz"
PARK_DEPTH = 1.0e4
"""Ended UAVs wait this far below the origin (routes stay within a few hundred units)."""
PARK_PITCH = 10.0
"""Distance between the parking spots of UAV i and i+1 along world x."""
STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS
CONTROL = mujoco.mjtState.mjSTATE_CTRL
CONTROL_AND_MOCAP = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_MOCAP_POS
"""What the rollout control vector of each substep holds: the actuator controls, then (with
obstacles) the (M, 3) obstacle positions, in the order of mjtState's bits."""
POINT_RADIUS = 0.05
"""Geom radius of a point obstacle (ObstacleConfig.radius = 0) in the physics model; the
pair margins keep the contact threshold at d_safe + radius whatever the geom size."""

_POOLS: weakref.WeakSet[rollout.Rollout] = weakref.WeakSet()
"""The live rollout thread pools made in this process."""
_INHERITED: list[rollout.Rollout] = []


def _keep_pools_in_child() -> None:
    """After os.fork: the child has none of its parent's pool threads, and destroying an
    inherited pool waits for them forever (a ProcessPoolExecutor worker that garbage-collects
    a batch hung); the child keeps them instead. Inherited backends make a new pool."""
    _INHERITED.extend(_POOLS)
    _POOLS.clear()


os.register_at_fork(after_in_child=_keep_pools_in_child)


def actuator_name(i: int, axis: int) -> str:
    return f"uav_{i}_{AXES[axis]}"


def contact_sensor_name(i: int, j: int) -> str:
    return f"contact_{i}_{j}"


def obstacle_sensor_name(i: int, j: int) -> str:
    """Contact sensor (and contact pair) of UAV i and obstacle j."""
    return f"contact_{names.uav(i)}_{names.obstacle(j)}"


def obstacle_pair_margins(limits: Limits, radius: float) -> tuple[float, float, float]:
    """(geom radius, margin, gap) of the UAV-obstacle contact pairs: a contact exactly when
    the centres are closer than d_safe + radius, none of them active (see the module
    docstring)."""
    geom = radius if radius > 0 else POINT_RADIUS
    margin = -(0.5 * limits.d_safe + geom + limits.d_safe)
    return geom, margin, 2.0 * limits.d_safe + radius


def parking_spots(num_uavs: int) -> FloatArray:
    """(N, 3) distinct far-away places where ended UAVs cannot touch anyone."""
    spots = np.zeros((num_uavs, 3))
    spots[:, 0] = PARK_PITCH * np.arange(num_uavs)
    spots[:, 2] = -PARK_DEPTH
    return spots


def filter_dynamics(physics: PhysicsConfig) -> mujoco.mjtDyn:
    """The actuator lag filter: act' = (ctrl - act) / lag, force = act.

    RK4 integrates the plain filter with the rest of the state (4th order; MuJoCo's exact
    filter update does not fit the RK4 stages: 6e-4 error in act after 20 steps of 0.05
    with lag 0.1, measured). The other integrators use the exact update, stable at any step.
    """
    if physics.integrator == "RK4":
        return mujoco.mjtDyn.mjDYN_FILTER
    return mujoco.mjtDyn.mjDYN_FILTEREXACT


def uav_spec(num_uavs: int, physics: PhysicsConfig, limits: Limits,
             num_obstacles: int = 0, obstacle_radius: float = 0.0) -> mujoco.MjSpec:
    """The MjSpec of one world's N UAVs, each at its parking spot, and M obstacles (mocap
    bodies, PARK_DEPTH above the origin until the first substep moves them)."""
    spec = mujoco.MjSpec()
    opt = spec.option
    opt.timestep = physics.timestep
    opt.integrator = INTEGRATORS[physics.integrator]
    opt.density = physics.drag
    opt.viscosity = 0.0
    opt.wind = list(physics.wind)
    radius, force = 0.5 * limits.d_safe, physics.mass * limits.a_max
    for i, spot in enumerate(parking_spots(num_uavs)):
        body = spec.worldbody.add_body(name=names.uav(i), pos=spot.tolist(), gravcomp=1.0)
        body.add_freejoint(name=names.uav(i))
        body.add_geom(name=names.uav(i), type=mujoco.mjtGeom.mjGEOM_SPHERE,
                      size=[radius, 0.0, 0.0], mass=physics.mass,
                      margin=-limits.d_safe, gap=limits.d_safe)
        for axis in range(3):
            actuator = spec.add_actuator(
                name=actuator_name(i, axis), trntype=mujoco.mjtTrn.mjTRN_JOINT,
                target=names.uav(i),
                gear=[float(axis == k) for k in range(3)] + [0.0, 0.0, 0.0],
                ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE, ctrlrange=[-force, force])
            if physics.lag > 0:
                actuator.dyntype = filter_dynamics(physics)
                actuator.dynprm = [physics.lag] + [0.0] * 9
    found_only = [1, 0, 1]  # contact sensor intprm: data "found" (a count), no reduction, 1 slot
    for i in range(num_uavs):
        for j in range(i + 1, num_uavs):
            spec.add_sensor(name=contact_sensor_name(i, j), type=mujoco.mjtSensor.mjSENS_CONTACT,
                            objtype=mujoco.mjtObj.mjOBJ_GEOM, objname=names.uav(i),
                            reftype=mujoco.mjtObj.mjOBJ_GEOM, refname=names.uav(j),
                            intprm=found_only)
    if num_obstacles:
        geom, margin, gap = obstacle_pair_margins(limits, obstacle_radius)
        for j in range(num_obstacles):
            body = spec.worldbody.add_body(name=names.obstacle(j), mocap=True,
                                           pos=[PARK_PITCH * j, 0.0, PARK_DEPTH])
            body.add_geom(name=names.obstacle(j), type=mujoco.mjtGeom.mjGEOM_SPHERE,
                          size=[geom, 0.0, 0.0], contype=0, conaffinity=0)
        for i in range(num_uavs):
            for j in range(num_obstacles):
                spec.add_pair(name=obstacle_sensor_name(i, j), geomname1=names.uav(i),
                              geomname2=names.obstacle(j), margin=margin, gap=gap)
                spec.add_sensor(name=obstacle_sensor_name(i, j),
                                type=mujoco.mjtSensor.mjSENS_CONTACT,
                                objtype=mujoco.mjtObj.mjOBJ_GEOM, objname=names.uav(i),
                                reftype=mujoco.mjtObj.mjOBJ_GEOM, refname=names.obstacle(j),
                                intprm=found_only)
    return spec


@functools.lru_cache(maxsize=16)
def uav_model(num_uavs: int, physics: PhysicsConfig, limits: Limits, num_obstacles: int = 0,
              obstacle_radius: float = 0.0) -> mujoco.MjModel:
    """The compiled model, cached per (N, PhysicsConfig, Limits, M, obstacle radius).
    Shared: do not modify it."""
    return uav_spec(num_uavs, physics, limits, num_obstacles, obstacle_radius).compile()


def check_timing(physics: PhysicsConfig, limits: Limits) -> None:
    """Raise ValueError unless timestep * substeps = dt and RK4 can integrate the lag."""
    if not math.isclose(physics.timestep * physics.substeps, limits.dt, rel_tol=1e-9):
        raise ValueError(f"PhysicsConfig.timestep * substeps = "
                         f"{physics.timestep:g} * {physics.substeps} must equal Limits.dt = "
                         f"{limits.dt:g}")
    if physics.integrator == "RK4" and 0 < physics.lag < 0.5 * physics.timestep:
        raise ValueError(f"PhysicsConfig.lag = {physics.lag:g} must be at least timestep/2 = "
                         f"{0.5 * physics.timestep:g} with RK4 (stability of the lag filter)")


class PhysicsBackend:
    """Backend of CorridorBatch for physics mode: S MuJoCo substeps per env step.

    The MuJoCo state is the truth for the flying UAVs; `positions`/`velocities` passed to
    `advance` are only used for the rows of UAVs that do not fly (returned unchanged).
    With obstacles, `advance` takes their path and ``obstacle_hit_substeps`` tells where
    MuJoCo saw UAV-obstacle contacts.
    """

    def __init__(self, num_worlds: int, num_uavs: int, config: EnvConfig):
        if num_worlds < 1 or num_uavs < 1:
            raise ValueError(f"PhysicsBackend needs num_worlds >= 1 and num_uavs >= 1, got "
                             f"{num_worlds} and {num_uavs}")
        physics = dataclasses.replace(config.physics, wind=tuple(map(float, config.physics.wind)))
        check_timing(physics, config.limits)
        self.limits, self.physics = config.limits, physics
        self.substeps = physics.substeps
        obstacles: ObstacleConfig = config.obstacles
        self.num_obstacles = obstacles.count
        # wind hashable for the cache; the thread count does not change the model
        self.model = uav_model(num_uavs, dataclasses.replace(physics, threads=0), config.limits,
                               obstacles.count, float(obstacles.radius) if obstacles.count else 0.0)
        b, n, s, m = num_worlds, num_uavs, self.substeps, self.model
        threads = min(physics.threads or os.cpu_count() or 1, b)
        self._nthread = threads if threads > 1 else 0
        self._pool = self._new_pool()
        self._data = [mujoco.MjData(m) for _ in range(max(threads, 1))]
        self._models = [m] * b
        rest = np.empty(mujoco.mj_stateSize(m, STATE))
        mujoco.mj_getState(m, self._data[0], rest, STATE)
        self._rest = rest
        self._state = np.tile(rest, (b, 1))
        self._trajectory = np.empty((b, s, rest.size))
        self._sensors = np.empty((b, s, m.nsensordata))
        self._control_spec = CONTROL_AND_MOCAP if self.num_obstacles else CONTROL
        self._control = np.zeros((b, s, m.nu + 3 * self.num_obstacles))
        self._obstacle_contacts = np.zeros((s, b, n, self.num_obstacles), dtype=bool)
        qpos = mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_TIME)
        qvel = qpos + m.nq
        act = qvel + m.nv
        self._qpos_cols, self._qvel_cols = np.arange(qpos, qvel), np.arange(qvel, act)
        self._pos_cols = qpos + 7 * np.arange(n)[:, None] + np.arange(3)
        self._vel_cols = qvel + 6 * np.arange(n)[:, None] + np.arange(3)
        per_uav = [qpos + 7 * np.arange(n)[:, None] + np.arange(7),
                   qvel + 6 * np.arange(n)[:, None] + np.arange(6)]
        if m.na:
            per_uav.append(act + 3 * np.arange(n)[:, None] + np.arange(3))
        self._uav_cols = np.concatenate(per_uav, axis=1)  # (N, C) every state entry of UAV i
        self._pairs = np.triu_indices(n, 1)

    def _new_pool(self) -> rollout.Rollout:
        pool = rollout.Rollout(nthread=self._nthread)
        if self._nthread:
            _POOLS.add(pool)
        self._pid = os.getpid()
        return pool

    @property
    def qpos(self) -> FloatArray:
        """(B, nq) MuJoCo joint positions of every world (a copy)."""
        return self._state[:, self._qpos_cols]

    @property
    def qvel(self) -> FloatArray:
        """(B, nv) MuJoCo joint velocities of every world (a copy)."""
        return self._state[:, self._qvel_cols]

    def reset_worlds(self, worlds: np.ndarray, positions: FloatArray,
                     velocities: FloatArray) -> None:
        """Start the listed worlds at rest-state MuJoCo data with the given (W, N, 3) states."""
        worlds = np.asarray(worlds)
        state = np.tile(self._rest, (len(worlds), 1))
        state[:, self._pos_cols] = positions
        state[:, self._vel_cols] = velocities
        self._state[worlds] = state

    def park(self, ended: np.ndarray) -> None:
        """Put the (B, N) ended UAVs back at their parking spots, at rest, actuators idle."""
        w, i = np.nonzero(ended)
        cols = self._uav_cols[i]
        self._state[w[:, None], cols] = self._rest[cols]

    def advance(self, positions: FloatArray, velocities: FloatArray, accel: FloatArray,
                flying: np.ndarray, obstacle_path: FloatArray | None = None
                ) -> tuple[FloatArray, FloatArray, np.ndarray]:
        """Run one env step of S substeps.

        accel: (B, N, 3) raw world-frame action accelerations; the force is
        m * commanded_acceleration(v, accel) (speed limit folded in), zero for UAVs not flying.
        obstacle_path: (S+1, B, M, 3) from ``obstacles.advance``, required with obstacles:
        obstacle j of world b is at obstacle_path[s, b, j] during substep s.
        Returns path (S+1, B, N, 3) of substep positions, velocities (B, N, 3) and
        contacts (S, B, N, N) bool: the UAV pairs in MuJoCo contact at path[s], the start of
        substep s (MuJoCo detects collisions before it integrates). The UAV-obstacle
        contacts of the same substeps are in ``obstacle_contacts``.
        """
        v = self._state[:, self._vel_cols]
        force = self.physics.mass * commanded_acceleration(v, accel, self.limits)
        force *= flying[..., None]
        b, s = force.shape[0], self.substeps
        if self.num_obstacles:
            expected = (s + 1, b, self.num_obstacles, 3)
            if obstacle_path is None or np.shape(obstacle_path) != expected:
                raise ValueError(f"obstacle_path must have shape {expected}, got "
                                 f"{None if obstacle_path is None else np.shape(obstacle_path)}")
            if obstacle_path[..., 2].min() < -0.5 * PARK_DEPTH:
                raise ValueError(f"an obstacle is below z = {-0.5 * PARK_DEPTH:g}, near the "
                                 "parked UAVs")
            nu = self.model.nu
            self._control[:, :, :nu] = force.reshape(b, 1, -1)
            self._control[:, :, nu:] = np.moveaxis(obstacle_path[:-1], 0, 1).reshape(b, s, -1)
        else:
            self._control[:] = force.reshape(b, 1, -1)
        if self._pid != os.getpid():              # inherited through a fork: no threads
            self._pool = self._new_pool()
        self._pool.rollout(self._models, self._data, self._state, self._control,
                           control_spec=self._control_spec, skip_checks=True,
                           nstep=self.substeps, state=self._trajectory, sensordata=self._sensors)
        self._state[:] = self._trajectory[:, -1]
        keep = ~flying[..., None]
        path = np.empty((self.substeps + 1,) + positions.shape)
        path[0] = positions
        path[1:] = np.moveaxis(self._trajectory[:, :, self._pos_cols], 1, 0)
        path[1:] = np.where(keep, positions, path[1:])
        new_velocities = np.where(keep, velocities, self._state[:, self._vel_cols])
        return path, new_velocities, self._contacts()

    @property
    def obstacle_contacts(self) -> np.ndarray:
        """(S, B, N, M) bool: UAV i and obstacle j in MuJoCo contact at the start of substep s
        of the last ``advance`` (a copy; M = 0 without obstacles)."""
        return self._obstacle_contacts.copy()

    def obstacle_hit_substeps(self) -> np.ndarray:
        """(B, N) first substep of the last ``advance`` on which MuJoCo saw each UAV touch an
        obstacle, S where none: what ``events.detect`` takes as obstacle_hit."""
        touch = self._obstacle_contacts.any(axis=-1)                          # (S, B, N)
        return np.where(touch.any(axis=0), touch.argmax(axis=0), self.substeps)

    def _contacts(self) -> np.ndarray:
        b, s, _ = self._sensors.shape
        n = self._pos_cols.shape[0]
        contacts = np.zeros((s, b, n, n), dtype=bool)
        pairs = len(self._pairs[0])
        touching = np.moveaxis(self._sensors[:, :, :pairs], 1, 0) > 0
        i, j = self._pairs
        contacts[:, :, i, j] = touching
        contacts[:, :, j, i] = touching
        if self.num_obstacles:
            self._obstacle_contacts = (np.moveaxis(self._sensors[:, :, pairs:], 1, 0) > 0
                                       ).reshape(s, b, n, self.num_obstacles)
        return contacts
