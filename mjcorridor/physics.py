"""MuJoCo backend of CorridorBatch (docs/design.md section 6): UAVs as free bodies pushed by forces
(``PhysicsConfig.body = "point"``) or flown on four rotors (``"quadrotor"``, below).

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

Quadrotors (``PhysicsConfig.quadrotor()``, units read as m, s, kg, N): each UAV body is the
airframe of ``control.Airframe`` (mass and inertia explicit, a visual core, four arms and
rotor discs as one mesh, the same collision sphere), under real gravity (no gravcomp), with
one thrust actuator per rotor site (site transmission: force along body z, the rotor's drag
torque about body z through the gear; ctrlrange [0, max_thrust]; first-order motor lag
``PhysicsConfig.lag``). Hovering needs thrust: the rest state (spawn, reset, parking) is
level with every motor filter at the hover thrust, and parked quadrotors hover. The policy
still commands an acceleration; ``control.FlightController`` turns it into rotor thrusts
at every substep, so the numpy backend runs the S substeps as S rollout calls of one MuJoCo
step each, the controller in NumPy between them (``_fly``; one chunk of worlds per thread).
The numba backend (``EnvConfig(backend="numba")``) flies the same steps compiled
(``_fly_compiled``, ``mjcorridor.flight``): each thread takes a range of worlds through all S
substeps in one call, the controller compiled and MuJoCo's C functions called directly,
with the same bits. A rollout call per substep pays the pool's thread wake-up 25 times per
env step: at B = 64, N = 5 two threads took longer than one (measured), so the numpy path
uses about one core, where the compiled one keeps both busy (docs/design.md section 6 has
the figures).

Air-relative drag (``PhysicsConfig.body_drag``, ``rotor_drag``; docs/weather.md): each UAV's
free joint has damping k = body_drag + rotor_drag on its translational dofs, -k v, which
MuJoCo evaluates at every integrator stage, and a force applied to them (qfrc_applied, in the
rollout control vector: ``air_force``) brings in the air of each world and substep: the
constant wind plus the world's ``EnvConfig.weather`` (``weather.WeatherState``, linear over
the env step), and for a quadrotor the part of the rotor drag along its rotor axis (taken at
the substep's start), so that the force is -body_drag v_rel - rotor_drag R diag(1, 1, 0) R^T
v_rel. A weather that is not calm needs that drag (``check_weather``). Without drag the model
is as before.

Instability: MuJoCo answers a NaN, Inf or huge value in qpos, qvel or qacc by resetting the
world (its UAVs would jump to their parking spots, which the swept checks read as breaches),
and ``rollout`` stops stepping a world after any warning. ``advance`` refuses such a step
instead, with a ValueError naming the world, before it changes any state
(``PhysicsBackend._check_stable``: a world's clock starts at one timestep and a reset puts
it back; the last state must be finite). MuJoCo's warning counters cannot tell the worlds
apart: the MjData belong to the rollout threads, and ``rollout`` clears them before each
world. A control beyond mjMAXVAL, which MuJoCo zeroes, is refused at construction
(``check_forces``).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import weakref
from concurrent.futures import ThreadPoolExecutor

import mujoco
import numpy as np
from mujoco import rollout

from . import names
from .config import EnvConfig, Limits, ObstacleConfig, PhysicsConfig
from .control import CF2_PROP_RADIUS, ROTOR_SPIN, ROTOR_XY, Airframe, FlightController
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
CLOCK = 0
"""Column of MuJoCo's clock (time) in a STATE vector (mjSTATE_TIME comes first). A world's
clock starts at one timestep, so that MuJoCo's automatic reset of an unstable world (to time
0, then one step: a clock of one timestep) always puts it back (``_check_stable``)."""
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


def has_drag(physics: PhysicsConfig) -> bool:
    """Whether the UAVs feel the air-relative drag: their free joints' translational dofs
    are damped by k = body_drag + rotor_drag (``uav_model``), and ``air_force`` is applied
    to them."""
    return physics.body_drag > 0 or physics.rotor_drag > 0


def air_force(physics: PhysicsConfig, air: FloatArray, quat: FloatArray | None = None,
              velocity: FloatArray | None = None) -> FloatArray:
    """(..., 3) the world-frame force applied to the UAVs (qfrc_applied of their free joints'
    translational dofs) in the air (..., 3): k air, k = body_drag + rotor_drag; for
    quadrotors (orientations quat (..., 4) (w, x, y, z) and velocities (..., 3) at the
    substep's start) plus rotor_drag b3 (b3 . (v - air)), b3 the body z axis. With the
    joints' damping -k v, the force is -body_drag (v - air) - rotor_drag (I - b3 b3^T)
    (v - air): the rotor drag's part along b3 is taken at the substep's start.
    ``flight.fly_worlds`` computes the same, operation for operation."""
    k = physics.body_drag + physics.rotor_drag
    if quat is None:
        return k * air
    qw, qx, qy, qz = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    b3x, b3y, b3z = 2 * (qx * qz + qw * qy), 2 * (qy * qz - qw * qx), 1 - 2 * (qx * qx + qy * qy)
    rx, ry, rz = (velocity[..., 0] - air[..., 0], velocity[..., 1] - air[..., 1],
                  velocity[..., 2] - air[..., 2])
    along = physics.rotor_drag * (b3x * rx + b3y * ry + b3z * rz)
    out = np.empty(air.shape)
    out[..., 0] = k * air[..., 0] + along * b3x
    out[..., 1] = k * air[..., 1] + along * b3y
    out[..., 2] = k * air[..., 2] + along * b3z
    return out


def rotor_name(i: int, k: int) -> str:
    """Site and thrust actuator of rotor k of quadrotor i."""
    return f"uav_{i}_rotor_{k}"


def airframe(physics: PhysicsConfig) -> Airframe:
    """The quadrotor of a ``PhysicsConfig(body="quadrotor")``: the Crazyflie 2 class airframe
    (``control.Airframe.crazyflie``) of its mass, rotor thrust limit and tilt limit."""
    return Airframe.crazyflie(physics.mass, physics.max_thrust, math.radians(physics.max_tilt))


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


QUADROTOR_PARTS = {"core": (0.016, 0.016, 0.006), "arm": 0.0035, "rotor": 0.002,
                   "rotor_height": 0.009}
"""Drawn shape of a quadrotor (m): core box half-sizes, arm half-width and half-height,
rotor disc half-thickness and its height above the arms; the arms reach the rotor axes
(``control.CF2_ARM``) and the discs have the propeller radius (``CF2_PROP_RADIUS``)."""
ROTOR_RGBA = ((0.85, 0.15, 0.15, 1.0), (0.85, 0.85, 0.88, 1.0))
"""Front rotors red, back rotors light grey: heading and tilt read in a picture."""
ARM_RGBA = (0.15, 0.15, 0.15, 1.0)
FRAME_MESH = "quadrotor"
"""Mesh asset of the airframe in the physics model (one visual geom ``uav_i_frame`` per UAV)."""


@dataclasses.dataclass(frozen=True)
class Part:
    """One drawn part of a quadrotor in its body frame: a box or a cylinder of half-sizes
    `size` at `pos`, turned by `yaw` about body z."""

    name: str
    type: mujoco.mjtGeom
    size: tuple[float, float, float]
    pos: tuple[float, float, float]
    yaw: float
    rgba: tuple[float, float, float, float]

    @property
    def quat(self) -> list[float]:
        return [math.cos(self.yaw / 2), 0.0, 0.0, math.sin(self.yaw / 2)]


def quadrotor_parts(frame: Airframe, scale: float = 1.0) -> list[Part]:
    """The core box, four arms (boxes from the centre to the rotor axes) and four rotor
    discs of an airframe, `scale` times life size (about 0.13 m across with the discs)."""
    core, arm, disc, height = (QUADROTOR_PARTS[k] for k in ("core", "arm", "rotor",
                                                            "rotor_height"))
    parts = [Part("core", mujoco.mjtGeom.mjGEOM_BOX, tuple(scale * h for h in core),
                  (0.0, 0.0, 0.0), 0.0, ARM_RGBA)]
    for k, (x, y) in enumerate(frame.arm * ROTOR_XY):
        parts.append(Part(f"arm_{k}", mujoco.mjtGeom.mjGEOM_BOX,
                          (scale * frame.arm / 2, scale * arm, scale * arm),
                          (scale * x / 2, scale * y / 2, 0.0), math.atan2(y, x), ARM_RGBA))
        parts.append(Part(f"rotor_{k}", mujoco.mjtGeom.mjGEOM_CYLINDER,
                          (scale * CF2_PROP_RADIUS, scale * disc, 0.0),
                          (scale * x, scale * y, scale * height), 0.0, ROTOR_RGBA[int(x < 0)]))
    return parts


def quadrotor_mesh(frame: Airframe, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3), faces (F, 3)) of the parts of ``quadrotor_parts`` as one mesh."""
    import trimesh

    pieces = []
    for part in quadrotor_parts(frame, scale):
        if part.type == mujoco.mjtGeom.mjGEOM_BOX:
            piece = trimesh.creation.box(extents=2 * np.asarray(part.size))
        else:
            piece = trimesh.creation.cylinder(radius=part.size[0], height=2 * part.size[1],
                                              sections=16)
        transform = trimesh.transformations.rotation_matrix(part.yaw, [0.0, 0.0, 1.0])
        transform[:3, 3] = part.pos
        pieces.append(piece.apply_transform(transform))
    mesh = trimesh.util.concatenate(pieces)
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


def add_quadrotor(spec: mujoco.MjSpec, body: mujoco.MjsBody, i: int, frame: Airframe,
                  physics: PhysicsConfig) -> None:
    """Make `body` quadrotor i: the airframe's mass and inertia (explicit, centred), the
    visual core, arms and rotors (``quadrotor_parts`` as the mesh FRAME_MESH), a site per
    rotor ``uav_i_rotor_k`` on its axis, and a
    thrust actuator of the same name on it: site transmission with gear (0, 0, 1, 0, 0,
    spin * torque_coefficient), so ctrl newtons push along body z at the rotor and turn the
    body about z by the rotor's drag torque; ctrlrange [0, max_thrust]; the first-order
    motor lag ``physics.lag``."""
    body.explicitinertial = True
    body.mass = frame.mass
    body.inertia = list(frame.inertia)
    body.ipos = [0.0, 0.0, 0.0]
    # one mesh, not nine geoms: MuJoCo moves every geom in every RK4 stage (nine cost 25%
    # of the step, measured; the mesh 5%)
    body.add_geom(name=f"{names.uav(i)}_frame", type=mujoco.mjtGeom.mjGEOM_MESH,
                  meshname=FRAME_MESH, contype=0, conaffinity=0, group=3, mass=0.0,
                  rgba=ARM_RGBA)
    for k, ((x, y), spin) in enumerate(zip(frame.arm * ROTOR_XY, ROTOR_SPIN, strict=True)):
        body.add_site(name=rotor_name(i, k), pos=[x, y, 0.0], group=3)
        actuator = spec.add_actuator(
            name=rotor_name(i, k), trntype=mujoco.mjtTrn.mjTRN_SITE, target=rotor_name(i, k),
            gear=[0.0, 0.0, 1.0, 0.0, 0.0, spin * frame.torque_coefficient],
            ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE, ctrlrange=[0.0, frame.max_thrust])
        if physics.lag > 0:
            actuator.dyntype = filter_dynamics(physics)
            actuator.dynprm = [physics.lag] + [0.0] * 9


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
    quadrotor = physics.body == "quadrotor"
    frame = airframe(physics) if quadrotor else None
    if quadrotor:
        opt.gravity = [0.0, 0.0, -frame.gravity]
        mesh = spec.add_mesh(name=FRAME_MESH, inertia=mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL)
        vertices, faces = quadrotor_mesh(frame)
        mesh.uservert = vertices.ravel().tolist()
        mesh.userface = faces.ravel().tolist()
    for i, spot in enumerate(parking_spots(num_uavs)):
        body = spec.worldbody.add_body(name=names.uav(i), pos=spot.tolist(),
                                       gravcomp=0.0 if quadrotor else 1.0)
        joint = body.add_freejoint(name=names.uav(i))
        if has_drag(physics):        # the drag's -k v (the rotational dofs: uav_model)
            joint.damping = [physics.body_drag + physics.rotor_drag, 0.0, 0.0]
        body.add_geom(name=names.uav(i), type=mujoco.mjtGeom.mjGEOM_SPHERE,
                      size=[radius, 0.0, 0.0], mass=physics.mass,
                      margin=-limits.d_safe, gap=limits.d_safe)
        if quadrotor:
            add_quadrotor(spec, body, i, frame, physics)
            continue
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
    """The compiled model, cached per (N, PhysicsConfig, Limits, M, obstacle radius), the
    drag's damping on the free joints' translational dofs only. Shared: do not modify it."""
    model = uav_spec(num_uavs, physics, limits, num_obstacles, obstacle_radius).compile()
    rotational = 6 * np.arange(num_uavs)[:, None] + np.arange(3, 6)
    model.dof_damping[rotational.ravel()] = 0.0
    return model


MAX_CONTROL_PERIOD = {"RK4": 0.05}
"""Longest substep (s) per integrator at which the quadrotor's closed loop (``control.Gains``,
0.02 s motor lag) is stable: the flight controller runs once per substep and holds its
thrust commands over it. Measured by recovering hovering quadrotors from tilts of 5-29
degrees and body rates of about 2 rad/s: with RK4 they settle within 3 env steps up to a
substep of 0.0625 and diverge at 0.083, so 0.05 keeps a margin. The other integrators
update the motor filters after the forces, a substep of extra delay in the loop: Euler
settles at 0.01 and keeps swinging by 10 degrees at 0.02, so they get
DEFAULT_CONTROL_PERIOD."""
DEFAULT_CONTROL_PERIOD = 0.01


def check_timing(physics: PhysicsConfig, limits: Limits) -> None:
    """Raise ValueError unless timestep * substeps = dt, RK4 can integrate the lag and (for a
    quadrotor) the substep is short enough for its flight controller."""
    if not math.isclose(physics.timestep * physics.substeps, limits.dt, rel_tol=1e-9):
        raise ValueError(f"PhysicsConfig.timestep * substeps = "
                         f"{physics.timestep:g} * {physics.substeps} must equal Limits.dt = "
                         f"{limits.dt:g}")
    if physics.integrator == "RK4" and 0 < physics.lag < 0.5 * physics.timestep:
        raise ValueError(f"PhysicsConfig.lag = {physics.lag:g} must be at least timestep/2 = "
                         f"{0.5 * physics.timestep:g} with RK4 (stability of the lag filter)")
    longest = MAX_CONTROL_PERIOD.get(physics.integrator, DEFAULT_CONTROL_PERIOD)
    if physics.body == "quadrotor" and physics.timestep > longest * (1 + 1e-9):
        raise ValueError(f"PhysicsConfig.timestep = {physics.timestep:g} is too long for the "
                         f"quadrotor's flight controller, which runs once per substep: at "
                         f"most {longest:g} with {physics.integrator} "
                         f"(PhysicsConfig.quadrotor() uses {physics.quadrotor().timestep:g})")


def check_forces(physics: PhysicsConfig, limits: Limits) -> None:
    """Raise ValueError if an actuator could be asked for more than mjMAXVAL (MuJoCo zeroes
    such a control and stops the world's rollout): the force mass * a_max of a point body,
    a quadrotor's max_thrust."""
    quadrotor = physics.body == "quadrotor"
    largest = physics.max_thrust if quadrotor else physics.mass * limits.a_max
    if not largest <= mujoco.mjMAXVAL:
        what = "PhysicsConfig.max_thrust" if quadrotor else "PhysicsConfig.mass * Limits.a_max"
        raise ValueError(f"{what} = {largest:g} is above {mujoco.mjMAXVAL:g}, the largest "
                         "control MuJoCo applies")


def check_weather(physics: PhysicsConfig) -> None:
    """Raise ValueError unless the UAVs can feel turbulence and gusts: the air moves them
    through the air-relative drag (body_drag, rotor_drag), and MuJoCo's fluid model
    (PhysicsConfig.drag) knows only the constant wind."""
    if not has_drag(physics):
        raise ValueError("EnvConfig.weather in physics mode needs PhysicsConfig.body_drag "
                         "(or rotor_drag) > 0: the air moves the UAVs through their drag "
                         "(config.CRAZYFLIE_DRAG, IRIS_DRAG; PhysicsConfig.delivery() has it)")
    if physics.drag > 0:
        raise ValueError("EnvConfig.weather in physics mode: PhysicsConfig.drag (MuJoCo's "
                         "fluid model) feels the constant wind only; set it to 0 and use "
                         "body_drag")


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
        physics = config.physics
        check_timing(physics, config.limits)
        check_forces(physics, config.limits)
        self.limits, self.physics = config.limits, physics
        self.weather = None
        if not config.weather.calm:
            check_weather(physics)
            from .weather import WeatherState
            self.weather = WeatherState(config.weather, physics.wind, config.limits.dt,
                                        num_worlds)
        self._drag = has_drag(physics)
        self._wind = np.array(physics.wind)
        self.substeps = physics.substeps
        obstacles: ObstacleConfig = config.obstacles
        self.num_obstacles = obstacles.count
        # the thread count does not change the model
        self.model = uav_model(num_uavs, dataclasses.replace(physics, threads=0), config.limits,
                               obstacles.count, float(obstacles.radius) if obstacles.count else 0.0)
        b, n, s, m = num_worlds, num_uavs, self.substeps, self.model
        threads = min(physics.threads or os.cpu_count() or 1, b)
        self._nthread = threads if threads > 1 else 0
        self.quadrotor = physics.body == "quadrotor"
        self._drive = (4 if self.quadrotor else 3) * n   # the thrust or force actuators
        self._compiled = self.quadrotor and config.backend == "numba"
        self._pool = self._new_pool()
        self._data = [mujoco.MjData(m) for _ in range(max(threads, 1))]
        self._models = [m] * b
        rest = np.empty(mujoco.mj_stateSize(m, STATE))
        mujoco.mj_getState(m, self._data[0], rest, STATE)
        rest[CLOCK] = physics.timestep
        qpos = mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_TIME)
        qvel = qpos + m.nq
        act = qvel + m.nv
        if self.quadrotor:
            self.airframe = airframe(physics)
            self._controller = FlightController(self.airframe)
            rest[act:act + m.na] = self.airframe.hover_thrust     # hovering rotors at rest
            self._rest_ctrl = np.full(m.nu, self.airframe.hover_thrust)
        self._rest = rest
        self._state = np.tile(rest, (b, 1))
        self._trajectory = np.empty((b, s, rest.size))
        self._sensors = np.empty((b, s, m.nsensordata))
        self._control_spec = CONTROL_AND_MOCAP if self.num_obstacles else CONTROL
        if self._drag:       # the air's force on each dof, after the controls
            self._control_spec |= mujoco.mjtState.mjSTATE_QFRC_APPLIED
        self._applied = slice(m.nu, m.nu + m.nv if self._drag else m.nu)
        self._control = np.zeros((b, s, self._applied.stop + 3 * self.num_obstacles))
        self._obstacle_contacts = np.zeros((s, b, n, self.num_obstacles), dtype=bool)
        self._qpos_cols, self._qvel_cols = np.arange(qpos, qvel), np.arange(qvel, act)
        self._pos_cols = qpos + 7 * np.arange(n)[:, None] + np.arange(3)
        self._vel_cols = qvel + 6 * np.arange(n)[:, None] + np.arange(3)
        per_uav = [qpos + 7 * np.arange(n)[:, None] + np.arange(7),
                   qvel + 6 * np.arange(n)[:, None] + np.arange(6)]
        if m.na:
            k = m.na // n                               # 3 force or 4 rotor filters
            per_uav.append(act + k * np.arange(n)[:, None] + np.arange(k))
        self._quat_cols = qpos + 7 * np.arange(n)[:, None] + np.arange(3, 7)
        self._omega_cols = qvel + 6 * np.arange(n)[:, None] + np.arange(3, 6)
        if self.quadrotor:  # one rollout call per substep: its outputs, (B, 1, .) each
            self._substates = np.empty((s, b, 1, rest.size))
            self._subsensors = np.empty((s, b, 1, m.nsensordata))
            self._step_control = np.zeros((b, 1, self._control.shape[-1]))
        self._uav_cols = np.concatenate(per_uav, axis=1)  # (N, C) every state entry of UAV i
        self._pairs = np.triu_indices(n, 1)
        if self._compiled:
            self._setup_compiled_flight()

    def _new_pool(self) -> rollout.Rollout:
        """The rollout thread pool and, for compiled flight, the threads that fly all
        worlds but the first range (the calling thread flies that one)."""
        pool = rollout.Rollout(nthread=self._nthread)
        if self._nthread:
            _POOLS.add(pool)
        self._workers = (ThreadPoolExecutor(self._nthread - 1, "mjcorridor-flight")
                         if self._compiled and self._nthread else None)
        self._pid = os.getpid()
        return pool

    def _setup_compiled_flight(self) -> None:
        """What ``flight.fly_worlds`` reads (the numba backend's quadrotors): MuJoCo's C
        functions, each thread's MjData and its arrays, a range of worlds per thread."""
        from . import flight

        b, n = self._state.shape[0], self._pos_cols.shape[0]
        self._mujoco_c = flight.mujoco_functions()
        self._flight_constants = flight.constants(self._controller)
        self._views = [(d.ctrl, d.mocap_pos, d.sensordata, d.qacc_warmstart, d.warning.number,
                        d.qfrc_applied) for d in self._data]
        self._columns = (self._pos_cols, self._vel_cols, self._quat_cols, self._omega_cols)
        self._ranges = np.linspace(0, b, len(self._data) + 1).round().astype(int)
        self._thrusts = np.empty((b, n, 4))
        self._no_obstacles = np.empty((self.substeps + 1, b, 0, 3))
        self._no_air = np.empty((b, self.substeps, n, 0))
        physics = self.physics
        self._drag_constants = np.array([physics.body_drag + physics.rotor_drag,
                                         physics.rotor_drag])
        # written by a step and swapped in only once it is stable
        self._spare = (np.empty_like(self._trajectory), np.empty_like(self._sensors))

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
        """Start the listed worlds at rest-state MuJoCo data with the given (W, N, 3) states
        (and their next weather episode)."""
        worlds = np.asarray(worlds)
        if self.weather is not None:
            self.weather.reset(worlds)
        state = np.tile(self._rest, (len(worlds), 1))
        state[:, self._pos_cols] = positions
        state[:, self._vel_cols] = velocities
        self._state[worlds] = state

    def park(self, ended: np.ndarray) -> None:
        """Put the (B, N) ended UAVs back at their parking spots, at rest, actuators idle."""
        w, i = np.nonzero(ended)
        cols = self._uav_cols[i]
        self._state[w[:, None], cols] = self._rest[cols]

    def launch(self, worlds: np.ndarray, uavs: np.ndarray, positions: FloatArray) -> None:
        """Put UAVs (worlds[k], uavs[k]) at rest at positions (K, 3), actuators idle (the
        departing UAVs of a traffic schedule; the others keep their state)."""
        cols = self._uav_cols[uavs]
        self._state[worlds[:, None], cols] = self._rest[cols]
        self._state[worlds[:, None], self._pos_cols[uavs]] = positions

    def advance(self, positions: FloatArray, velocities: FloatArray, accel: FloatArray,
                flying: np.ndarray, obstacle_path: FloatArray | None = None
                ) -> tuple[FloatArray, FloatArray, np.ndarray]:
        """Run one env step of S substeps.

        accel: (B, N, 3) raw world-frame action accelerations; the command is
        commanded_acceleration(v, accel) (speed limit folded in), zero for UAVs not flying:
        the force m * command of a point body, or what a quadrotor's flight controller
        tracks (a UAV that does not fly hovers where it is).
        obstacle_path: (S+1, B, M, 3) from ``obstacles.advance``, required with obstacles:
        obstacle j of world b is at obstacle_path[s, b, j] during substep s.
        Returns path (S+1, B, N, 3) of substep positions, velocities (B, N, 3) and
        contacts (S, B, N, N) bool: the UAV pairs in MuJoCo contact at path[s], the start of
        substep s (MuJoCo detects collisions before it integrates). The UAV-obstacle
        contacts of the same substeps are in ``obstacle_contacts``.
        """
        b, s = accel.shape[0], self.substeps
        if self.num_obstacles:
            expected = (s + 1, b, self.num_obstacles, 3)
            if obstacle_path is None or np.shape(obstacle_path) != expected:
                raise ValueError(f"obstacle_path must have shape {expected}, got "
                                 f"{None if obstacle_path is None else np.shape(obstacle_path)}")
            if obstacle_path[..., 2].min() < -0.5 * PARK_DEPTH:
                raise ValueError(f"an obstacle is below z = {-0.5 * PARK_DEPTH:g}, near the "
                                 "parked UAVs")
        if self._pid != os.getpid():              # inherited through a fork: no threads
            self._pool = self._new_pool()
        v = self._state[:, self._vel_cols]
        command = commanded_acceleration(v, accel, self.limits)
        command *= flying[..., None]
        air = self._air(flying)
        try:
            if self.quadrotor:
                self._fly(command, obstacle_path, air)
            else:
                self._push(command, obstacle_path, air)
        except ValueError:
            if self.weather is not None:
                self.weather.undo_step()
            raise
        keep = ~flying[..., None]
        path = np.empty((self.substeps + 1,) + positions.shape)
        path[0] = positions
        path[1:] = np.moveaxis(self._trajectory[:, :, self._pos_cols], 1, 0)
        path[1:] = np.where(keep, positions, path[1:])
        new_velocities = np.where(keep, velocities, self._state[:, self._vel_cols])
        return path, new_velocities, self._contacts()

    def _air(self, flying: np.ndarray) -> FloatArray | None:
        """(B, S, N, 3) the air's velocity at the middle of each substep for the flying UAVs
        (0 for the others, which wait in still air), or None without drag: the constant wind
        plus the weather, linear between its values at the ends of the env step (so its
        mean over the step is kinematic mode's (w_k + w_k+1) / 2). Steps the weather."""
        if not self._drag:
            return None
        s = self.substeps
        air = np.broadcast_to(self._wind, (flying.shape[0], s, 3))
        if self.weather is not None:
            if not self.weather.started.all():   # worlds a loaded batch never reset
                self.weather.reset(np.flatnonzero(~self.weather.started))
            before = self.weather.velocity
            change = self.weather.step() - before
            fraction = (np.arange(s) + 0.5) / s
            air = air + (before[:, None, :] + fraction[None, :, None] * change[:, None, :])
        return np.where(flying[:, None, :, None], air[:, :, None, :], 0.0)

    def _push(self, accel: FloatArray, obstacle_path: FloatArray | None,
              air: FloatArray | None) -> None:
        """Point bodies: the force m * accel held over all S substeps, one rollout call; with
        drag, the air's force of each substep (``air_force``) on the translational dofs."""
        force = self.physics.mass * accel
        b, s, n = force.shape[0], self.substeps, force.shape[1]
        self._control[:, :, :self._drive] = force.reshape(b, 1, -1)
        if air is not None:
            applied = self._control[:, :, self._applied].reshape(b, s, n, 6)
            applied[..., :3] = air_force(self.physics, air)
            self._control[:, :, self._applied] = applied.reshape(b, s, -1)
        if self.num_obstacles:
            self._control[:, :, self._applied.stop:] = np.moveaxis(
                obstacle_path[:-1], 0, 1).reshape(b, s, -1)
        self._pool.rollout(self._models, self._data, self._state, self._control,
                           control_spec=self._control_spec, skip_checks=True,
                           nstep=self.substeps, state=self._trajectory, sensordata=self._sensors)
        self._check_stable(self._state[:, CLOCK], self._trajectory)
        self._state[:] = self._trajectory[:, -1]

    def _fly(self, accel: FloatArray, obstacle_path: FloatArray | None,
             air: FloatArray | None) -> None:
        """Quadrotors: the flight controller sets the rotor thrusts from the state at the
        start of every substep (one rollout call of one MuJoCo step each), tracking the
        kinematic path of the command accel from the state at the start of the env step.
        With drag, the air's force (``air_force``) from the substep's air and the state at
        the substep's start."""
        if self._compiled:
            self._fly_compiled(accel, obstacle_path, air)
            return
        b, s, h = accel.shape[0], self.substeps, self.physics.timestep
        control, ctl, drive = self._step_control, self._controller, self._drive
        n = accel.shape[1]
        state = self._state
        p0, v0 = state[:, self._pos_cols], state[:, self._vel_cols]
        # one chunk of worlds per thread: the default (10 per thread) costs more in
        # dispatch than one MuJoCo step of a few worlds (2.3x the call time, measured)
        chunk = -(-b // max(self._nthread, 1))
        before = control.copy()     # rotor_thrusts without lag reads it: kept if a step fails
        for k in range(s):
            t = k * h
            thrust = ctl(state[:, self._pos_cols], state[:, self._vel_cols],
                         state[:, self._quat_cols], state[:, self._omega_cols], accel,
                         p0 + t * v0 + (0.5 * t * t) * accel, v0 + t * accel)
            control[:, 0, :drive] = thrust.reshape(b, drive)
            if air is not None:
                applied = control[:, 0, self._applied].reshape(b, n, 6)
                applied[..., :3] = air_force(self.physics, air[:, k], state[:, self._quat_cols],
                                             state[:, self._vel_cols])
                control[:, 0, self._applied] = applied.reshape(b, -1)
            if self.num_obstacles:
                control[:, 0, self._applied.stop:] = obstacle_path[k].reshape(b, -1)
            out = self._substates[k]
            self._pool.rollout(self._models, self._data, state, control,
                               control_spec=self._control_spec, skip_checks=True, nstep=1,
                               state=out, sensordata=self._subsensors[k], chunk_size=chunk)
            try:
                self._check_stable(state[:, CLOCK], out, k)
            except ValueError:
                control[:] = before
                raise
            state = out[:, 0]
        self._trajectory[:] = np.moveaxis(self._substates[:, :, 0], 0, 1)
        self._sensors[:] = np.moveaxis(self._subsensors[:, :, 0], 0, 1)
        self._state[:] = state

    def _fly_compiled(self, accel: FloatArray, obstacle_path: FloatArray | None,
                      air: FloatArray | None) -> None:
        """`_fly` of the numba backend, the same bits: ``flight.fly_worlds`` flies each
        thread's range of worlds through all S substeps (one dispatch per env step, where
        a rollout call per substep costs more in thread wake-ups than it gains: measured).
        The substeps are then checked one by one as `_fly` checks them."""
        from .flight import fly_worlds

        path = (np.ascontiguousarray(obstacle_path, dtype=float) if self.num_obstacles
                else self._no_obstacles)
        accel = np.ascontiguousarray(accel, dtype=float)
        air = self._no_air if air is None else np.ascontiguousarray(air)
        state, (trajectory, sensors) = self._state, self._spare

        def fly(t: int) -> None:
            fly_worlds(self._mujoco_c, self.model._address, self._data[t]._address,
                       self._views[t], int(STATE), state, accel, path, air, self._drag_constants,
                       self._columns,
                       self._flight_constants, self.physics.timestep, trajectory, sensors,
                       self._thrusts, self._ranges[t], self._ranges[t + 1])

        others = [self._workers.submit(fly, t) for t in range(1, len(self._data))]
        fly(0)
        for other in others:
            other.result()
        clock = state[:, CLOCK]
        for k in range(self.substeps):
            self._check_stable(clock, trajectory[:, k:k + 1], k)
            clock = trajectory[:, k, CLOCK]
        self._spare = self._trajectory, self._sensors
        self._trajectory, self._sensors = trajectory, sensors
        self._step_control[:, 0, :self._drive] = self._thrusts.reshape(-1, self._drive)
        self._state[:] = trajectory[:, -1]

    def _check_stable(self, clock: FloatArray, states: FloatArray, first: int = 0) -> None:
        """Raise ValueError naming the first world that MuJoCo reset or stopped in the states
        (B, n, nstate) it just stepped from clocks (B,), the first of them substep `first` of
        the env step. After "Nan, Inf or huge value" in qpos, qvel or qacc MuJoCo resets the
        world (its clock goes back to one timestep); after any warning ``rollout`` stops
        stepping it (its clock stops); RK4 checks only its first stage, so the last state
        must also be finite and within mjMAXVAL. Per-world warning counters are no help:
        the MjData belong to the threads, and ``rollout`` clears them before each world.
        Nothing of the backend's state has been changed yet."""
        h, n = self.physics.timestep, states.shape[1]
        behind = states[:, :, CLOCK] < clock[:, None] + (np.arange(n) + 0.5) * h    # (B, n)
        huge = ~(np.abs(states[:, -1]) <= mujoco.mjMAXVAL).all(axis=1)   # NaN fails <= too
        worlds = np.flatnonzero(behind.any(axis=1) | huge)
        if not len(worlds):
            return
        w = worlds[0]
        substep = first + (int(behind[w].argmax()) if behind[w].any() else n - 1)
        others = f" (and {len(worlds) - 1} other worlds)" if len(worlds) > 1 else ""
        raise ValueError(f"MuJoCo's simulation of world {w}{others} became unstable by substep "
                         f"{substep + 1} of {self.substeps} of this env step (a NaN, Inf or "
                         f"huge value in its state or accelerations, which MuJoCo answers by "
                         f"resetting the world): the step is refused and the physics state is "
                         f"unchanged; shorten PhysicsConfig.timestep, or lower "
                         f"PhysicsConfig.drag or Limits.a_max")

    @property
    def quaternions(self) -> FloatArray:
        """(B, N, 4) MuJoCo orientations (w, x, y, z) of the UAVs (a copy): the attitude of a
        quadrotor (a point body never turns)."""
        return self._state[:, self._quat_cols]

    @property
    def rotor_thrusts(self) -> FloatArray:
        """(B, N, 4) current thrust of each rotor (the motor filters' state) of quadrotors."""
        if not self.quadrotor:
            raise ValueError("rotor_thrusts: the UAVs are not quadrotors")
        n = self._pos_cols.shape[0]
        if self.model.na:
            return self._state[:, self._uav_cols[:, -4:]].reshape(-1, n, 4)
        return self._step_control[:, 0, :self._drive].reshape(-1, n, 4)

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
