"""Building the MJCF scene of a route or a corridor network: tube meshes, discs, cameras,
lights, UAV bodies and obstacle bodies (mocap, visual only).

Tubes are visual only (contype = conaffinity = 0): breaches are measured analytically,
never by mesh contact (MuJoCo would collide a tube mesh by its convex hull).
"""

from __future__ import annotations

import hashlib
import math

import mujoco
import numpy as np
import trimesh

from .. import names
from ..config import EnvConfig
from ..control import CF2_PROP_RADIUS
from ..geometry import Corridor, Cylinder, frame_from_axis
from ..networks import Network
from ..physics import airframe, quadrotor_parts
from ..routes import Route
from ..spawn import spawn_positions
from .network import corridor_elements, graph_elements
from .obstacles import OBSTACLE_RGBA, POINT_RADIUS, SceneObstacles, param_elements

BODY_TEXT = "uavs_body"
"""Custom text of a scene: how its UAVs are drawn, a PhysicsConfig body ("point": spheres,
"quadrotor": quadrotors); kept by regen."""
TUBE_SEGMENTS = 40
TUBE_PITCH = 1.0
MAX_ROWS = 96

CORRIDOR_RGBA = {names.CYLINDER_TYPE: (0.25, 0.65, 1.0, 0.22),
                 names.TORUS_TYPE: (0.80, 0.45, 1.0, 0.22)}
DISC_RGBA = {"first": (0.2, 0.9, 0.3, 0.5), "middle": (1.0, 1.0, 1.0, 0.15),
             "last": (1.0, 0.8, 0.1, 0.6)}
UAV_RGBA = (1.0, 0.85, 0.1, 1.0)
VIEW_AZIMUTH, VIEW_ELEVATION, FOVY = math.radians(-120.0), math.radians(35.0), 45.0
TRACKING_DISTANCE = 14.0

# ------------------------------------------------------------------ parameters and meshes


def corridor_fields(corridor: Corridor) -> tuple[str, dict[str, np.ndarray]]:
    """(type name, {field: values}) of a corridor, as stored in the MJCF."""
    if isinstance(corridor, Cylinder):
        return names.CYLINDER_TYPE, {"anchor": corridor.anchor, "direction": corridor.direction,
                                     "radius": np.array([corridor.radius]),
                                     "length": np.array([corridor.length])}
    return names.TORUS_TYPE, {"anchor": corridor.anchor, "axis": corridor.axis,
                              "begin": corridor.entry_center, "end": corridor.exit_center,
                              "radius": np.array([corridor.radius])}


def stored_fields(corridor: Corridor) -> tuple[str, dict[str, str]]:
    """(type name, {field: the text of its values}) as a scene file stores them: full
    precision, repr round-trips."""
    kind, fields = corridor_fields(corridor)
    return kind, {k: " ".join(repr(float(x)) for x in v) for k, v in fields.items()}


def params_hash(kind: str, fields: dict[str, str]) -> str:
    """A short hash of a corridor's parameters as the scene file stores them (its type and
    the text of each field, ``stored_fields``): what its mesh was generated from. The text,
    not the numbers read from it: reading normalises directions with float arithmetic that
    rounds differently from one CPU to another, the text is the same everywhere."""
    text = kind + ";" + ";".join(f"{k}={v}" for k, v in fields.items())
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def tube_mesh(corridor: Corridor, segments: int = TUBE_SEGMENTS,
              pitch: float = TUBE_PITCH) -> trimesh.Trimesh:
    """The open lateral wall of a corridor (no end caps) in world coordinates.

    Rows of `segments` vertices around the tube: at both ends of a cylinder (its wall is
    straight along the axis), every ~`pitch` length units along a torus's centreline.
    Faces are wound so that their normals point out of the corridor.
    """
    around = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    r = corridor.radius
    if isinstance(corridor, Cylinder):
        rows = 2
        z = np.linspace(-0.5 * corridor.length, 0.5 * corridor.length, rows)
        ca, sa = np.cos(around)[None], np.sin(around)[None]
        normal = np.stack(np.broadcast_arrays(ca, sa, 0.0 * z[:, None]), axis=-1)
        q = np.stack(np.broadcast_arrays(r * ca, r * sa, z[:, None]), axis=-1)
    else:
        rows = min(MAX_ROWS, max(2, math.ceil(corridor.centerline_length / pitch) + 1))
        t = np.linspace(corridor.mu, 0.5 * np.pi, rows)[:, None]
        ring = corridor.major + r * np.cos(around)[None]
        q = np.stack(np.broadcast_arrays(ring * np.cos(t), ring * np.sin(t),
                                         r * np.sin(around)[None]), axis=-1)
        normal = np.stack(np.broadcast_arrays(np.cos(around) * np.cos(t),
                                              np.cos(around) * np.sin(t),
                                              np.sin(around)[None]), axis=-1)
    i, j = np.meshgrid(np.arange(rows - 1), np.arange(segments), indexing="ij")
    a, b = i * segments + j, i * segments + (j + 1) % segments
    c, d = b + segments, a + segments
    faces = np.concatenate([np.stack([a, b, c], -1), np.stack([a, c, d], -1)]).reshape(-1, 3)
    vertices = corridor.from_standard(q.reshape(-1, 3))
    normals = corridor.from_standard_vectors(normal.reshape(-1, 3))
    f0 = vertices[faces[0]]
    if np.cross(f0[1] - f0[0], f0[2] - f0[0]) @ normals[faces[0, 0]] < 0:
        faces = faces[:, ::-1]
    return trimesh.Trimesh(vertices, faces, vertex_normals=normals, process=False)


# ------------------------------------------------------------------ building the MjSpec


def _quat(rotation_columns: np.ndarray) -> np.ndarray:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rotation_columns).ravel())
    return quat


def _look_at(position: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Quaternion of a camera at `position` looking at `target`, world z up."""
    forward = (target - position) / np.linalg.norm(target - position)
    x = np.cross(forward, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    return _quat(np.stack([x, np.cross(-forward, x), -forward], axis=1))


def _view_direction() -> np.ndarray:
    ce = math.cos(VIEW_ELEVATION)
    return np.array([ce * math.cos(VIEW_AZIMUTH), ce * math.sin(VIEW_AZIMUTH),
                     math.sin(VIEW_ELEVATION)])


def route_bounds(route: Route | Network) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) corners of a box around every corridor's tube (of a route or network)."""
    pts = np.concatenate([c.centerline(np.linspace(0, 1, 33)) for c in route.corridors])
    r = max(c.radius for c in route.corridors)
    return pts.min(axis=0) - r, pts.max(axis=0) + r


def _add_assets(spec: mujoco.MjSpec) -> None:
    spec.add_texture(name=names.SKY_TEXTURE, type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, rgb1=[0.55, 0.7, 0.9],
                     rgb2=[0.1, 0.12, 0.2], width=512, height=3072)
    spec.add_texture(name=names.GRID_TEXTURE, type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, mark=mujoco.mjtMark.mjMARK_EDGE,
                     rgb1=[0.22, 0.25, 0.28], rgb2=[0.26, 0.29, 0.32], markrgb=[0.6, 0.6, 0.6],
                     width=300, height=300)
    grid = spec.add_material(name=names.GRID_MATERIAL, texrepeat=[0.25, 0.25], texuniform=True)
    grid.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = names.GRID_TEXTURE
    # Little specular light, so that a UAV's colour (its status when rendered) reads true.
    spec.add_material(name=names.UAV_MATERIAL, specular=0.1, shininess=0.2)


def _add_world(spec: mujoco.MjSpec, route: Route | Network) -> None:
    low, high = route_bounds(route)
    center = 0.5 * (low + high)
    world = spec.worldbody
    floor_z = min(0.0, low[2] - 2.0)
    half = 0.5 * (high[:2] - low[:2]) + 15.0
    world.add_geom(name=names.FLOOR, type=mujoco.mjtGeom.mjGEOM_PLANE,
                   size=[half[0], half[1], 1.0], pos=[center[0], center[1], floor_z],
                   material=names.GRID_MATERIAL, contype=0, conaffinity=0)
    world.add_light(name=names.SUN, type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                    pos=[center[0], center[1], high[2] + 30.0], dir=[0.3, 0.2, -1.0],
                    diffuse=[0.45, 0.45, 0.45], specular=[0.1, 0.1, 0.1], castshadow=False)
    world.add_light(name=names.FILL_LIGHT, type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                    pos=[center[0], center[1], high[2] + 30.0], dir=[-0.4, 0.5, -0.6],
                    diffuse=[0.2, 0.2, 0.22], specular=[0.0, 0.0, 0.0], castshadow=False)
    reach = np.linalg.norm(high - low) / 2
    eye = center + _view_direction() * reach / math.sin(math.radians(FOVY) / 2) * 0.85
    world.add_camera(name=names.OVERVIEW_CAMERA, pos=eye, quat=_look_at(eye, center), fovy=FOVY)
    swarm = world.add_body(name=names.SWARM_BODY, mocap=True,
                           pos=route.corridors[0].entry_center)
    offset = _view_direction() * TRACKING_DISTANCE
    swarm.add_camera(name=names.TRACKING_CAMERA, pos=offset,
                     quat=_look_at(offset, np.zeros(3)), fovy=FOVY)


def _discs(route: Route | Network) -> list[tuple[np.ndarray, np.ndarray, float, str]]:
    """(centre, normal, radius, role) of each disc site: a route's entry, the discs between
    its corridors and its exit; a network's discs by number (roles: "first" an origin,
    "last" a destination, "middle" the rest)."""
    if isinstance(route, Network):
        return [(route.disc_center[d], route.disc_normal[d], float(route.disc_radius[d]),
                 "first" if d in route.origins else "last" if d in route.destinations
                 else "middle") for d in range(route.num_discs)]
    discs = [(c.entry_center, c.entry_normal, c.radius) for c in route.corridors]
    last = route.corridors[-1]
    discs.append((last.exit_center, last.exit_normal, last.radius))
    return [(*disc, "first" if j == 0 else "last" if j == len(discs) - 1 else "middle")
            for j, disc in enumerate(discs)]


def _add_corridors(spec: mujoco.MjSpec, route: Route | Network) -> None:
    for k, corridor in enumerate(route.corridors):
        kind, _ = corridor_fields(corridor)
        tube = tube_mesh(corridor)
        mesh = spec.add_mesh(name=names.corridor(k),
                             inertia=mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL)
        mesh.uservert = tube.vertices.ravel().tolist()
        mesh.usernormal = tube.vertex_normals.ravel().tolist()
        mesh.userface = tube.faces.ravel().tolist()
        spec.worldbody.add_geom(name=names.corridor(k), type=mujoco.mjtGeom.mjGEOM_MESH,
                                meshname=names.corridor(k), rgba=CORRIDOR_RGBA[kind],
                                contype=0, conaffinity=0, group=1)
    for j, (center, normal, radius, role) in enumerate(_discs(route)):
        spec.worldbody.add_site(name=names.disc(j), type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                                size=[radius, 0.02, 0.0], pos=center,
                                quat=_quat(frame_from_axis(normal).T), rgba=DISC_RGBA[role])


def uav_positions(route: Route | Network, num_uavs: int, config: EnvConfig) -> np.ndarray:
    """(N, 3) where a scene puts its UAV bodies: on the spawn grid of the route's entry
    disc; on a network, UAV i on origin i % O's disc (as the batch shares them out, in slot
    order), each origin's UAVs on its own spawn grid."""
    if isinstance(route, Network):
        starts = [(route.disc_center[d], route.disc_normal[d], float(route.disc_radius[d]))
                  for d in route.origins]
    else:
        first = route.corridors[0]
        starts = [(first.entry_center, first.entry_normal, first.radius)]
    positions = np.empty((num_uavs, 3))
    for o, (center, normal, radius) in enumerate(starts):
        slots = np.arange(o, num_uavs, len(starts))
        if len(slots):
            positions[slots] = spawn_positions(
                np.asarray(center, dtype=float)[None], frame_from_axis(normal)[None], radius,
                len(slots), config.spawn)[0]
    return positions


def _add_uavs(spec: mujoco.MjSpec, route: Route | Network, num_uavs: int,
              config: EnvConfig) -> None:
    for i, pos in enumerate(uav_positions(route, num_uavs, config)):
        body = spec.worldbody.add_body(name=names.uav(i), pos=pos)
        body.add_freejoint(name=names.uav(i))
        if config.physics.body == "quadrotor":
            add_quadrotor_geoms(body, i, config)
            continue
        body.add_geom(name=names.uav(i), type=mujoco.mjtGeom.mjGEOM_SPHERE,
                      size=[config.limits.d_safe / 2, 0.0, 0.0], rgba=UAV_RGBA,
                      material=names.UAV_MATERIAL,
                      contype=0, conaffinity=0)


def quadrotor_scale(config: EnvConfig) -> float:
    """How much larger than life a scene draws a quadrotor: so that it spans d_safe (rotor
    tip to rotor tip across the diagonal), 3.2 times the 0.13 m Crazyflie at d_safe = 0.4
    (life size it would be a few pixels in a view of the route)."""
    frame = airframe(config.physics)
    return config.limits.d_safe / (2 * (frame.arm + CF2_PROP_RADIUS))


def add_quadrotor_geoms(body: mujoco.MjsBody, i: int, config: EnvConfig) -> None:
    """UAV i drawn as a quadrotor on its free body: the core box ``uav_i`` in the UAV colour
    (the geom a renderer recolours by status), four arms ``uav_i_arm_k`` and four rotor
    discs ``uav_i_rotor_k`` (front ones red, so heading and attitude read in a frame) of
    ``physics.quadrotor_parts``, enlarged by ``quadrotor_scale``. Visual only: nothing
    collides. The body's orientation (qpos) is the quadrotor's attitude."""
    frame = airframe(config.physics)
    for part in quadrotor_parts(frame, quadrotor_scale(config)):
        core = part.name == "core"
        body.add_geom(name=names.uav(i) if core else f"{names.uav(i)}_{part.name}",
                      type=part.type, size=list(part.size), pos=list(part.pos), quat=part.quat,
                      rgba=UAV_RGBA if core else part.rgba, material=names.UAV_MATERIAL,
                      contype=0, conaffinity=0)


def add_obstacle_bodies(spec: mujoco.MjSpec, kinds: np.ndarray, positions: np.ndarray,
                        radius: float) -> None:
    """Obstacle j as the mocap body ``obstacle_j`` at positions[j] with a sphere geom of the
    obstacle radius (POINT_RADIUS for points), grey if static, red if mobile; visual only
    (it collides with nothing). Mocap, so that a renderer moves it by ``mocap_pos``."""
    size = radius if radius > 0 else POINT_RADIUS
    for j, (kind, position) in enumerate(zip(kinds, positions, strict=True)):
        body = spec.worldbody.add_body(name=names.obstacle(j), mocap=True,
                                       pos=np.asarray(position, dtype=float))
        body.add_geom(name=names.obstacle(j), type=mujoco.mjtGeom.mjGEOM_SPHERE,
                      size=[size, 0.0, 0.0], rgba=OBSTACLE_RGBA[int(kind)],
                      material=names.UAV_MATERIAL, contype=0, conaffinity=0)


def build(route: Route | Network, num_uavs: int, config: EnvConfig | None = None,
          obstacles: SceneObstacles | None = None) -> mujoco.MjSpec:
    """The MJCF scene of a route, or of a corridor network (``networks.Network``), with
    `num_uavs` UAV bodies (meshes held in memory).

    Visual only: the UAVs are free bodies with spheres of radius d_safe / 2 that collide
    with nothing (quadrotors drawn to span d_safe with ``config.physics.body ==
    "quadrotor"``: ``add_quadrotor_geoms``); the physics backend builds its own model.
    obstacles: the scene's obstacles (scene.obstacles), stored in the custom numerics and
    shown as bodies (static ones at their homes, mobile ones at an example start).
    The body is stored as the custom text BODY_TEXT. A network's graph is stored next to
    its corridors' fields (scene.network: corridor_k_entry_disc, corridor_k_exit_disc,
    network_origins, network_destinations, network_path_q), its discs are the sites
    ``disc_d`` by network disc number, and UAV i stands on origin i % O.
    """
    if not isinstance(num_uavs, int | np.integer) or num_uavs < 1:
        raise ValueError(f"num_uavs must be a positive integer, got {num_uavs!r}")
    config = config or EnvConfig()
    spec = mujoco.MjSpec()
    network = route if isinstance(route, Network) else None
    spec.modelname = "corridors_network" if network is not None else f"corridors_{route.spec}"
    spec.compiler.degree = False
    spec.visual.global_.offwidth, spec.visual.global_.offheight = 1280, 720
    # Lights add up to about 1 where they all shine, so that colours do not saturate.
    spec.visual.headlight.ambient = [0.2, 0.2, 0.2]
    spec.visual.headlight.diffuse = [0.3, 0.3, 0.3]
    spec.visual.map.zfar = 200.0
    _add_assets(spec)
    _add_world(spec, route)
    _add_corridors(spec, route)
    _add_uavs(spec, route, num_uavs, config)
    if obstacles is not None and obstacles.config.count:
        add_obstacle_bodies(spec, obstacles.kinds(), obstacles.example_positions(route),
                            obstacles.config.radius)
    spec.add_text(name=BODY_TEXT, data=config.physics.body)
    for k, corridor in enumerate(route.corridors):
        kind, fields = corridor_fields(corridor)
        spec.add_text(name=names.corridor_field(k, "type"), data=kind)
        for field, values in fields.items():
            spec.add_numeric(name=names.corridor_field(k, field), data=list(values))
        for name, values in corridor_elements(network, k) if network is not None else ():
            spec.add_numeric(name=name, data=values)
    for name, values in graph_elements(network) if network is not None else ():
        spec.add_numeric(name=name, data=values)
    if obstacles is not None:
        for name, values in param_elements(obstacles):
            spec.add_numeric(name=name, data=values)
    return spec
