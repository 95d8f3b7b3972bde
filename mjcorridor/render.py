"""Rendering corridor rollouts: headless frames with ``mujoco.Renderer`` and a live window
with MuJoCo's viewer (mujoco imported lazily).

Rollouts are recorded first (``rollout`` / ``Recorder``: UAV positions, attitudes and
status, and the obstacle positions, per step) and rendered afterwards (``replay``) by
writing the UAV positions and attitude quaternions into the qpos of the visual scene of
``mjcorridor.scene`` (the obstacles into its mocap bodies) and calling ``mj_forward``, so
rendering never touches the simulation. A recording, a frame and the live viewer take a
``Route`` or a corridor ``Network`` (``layout_of(batch)``: ``scene.build`` draws every
corridor's tube and every disc, origins green; with color_by "destination" each
destination disc is drawn in its destination's colour).

UAV colours (``color_by``): "status" (STATUS_RGBA, the default on a route), "destination"
(the default on a network: each UAV in the colour of its destination, DESTINATION_RGBA by
``batch.destinations``) or "path" (by ``batch.path_index``, the same palette); in the last
two an ended UAV keeps its colour greyed (``ended_rgba``) and a waiting one is hidden.

With ``PhysicsConfig(body="quadrotor")`` in the config the scene draws each UAV as a
quadrotor (core, arms, rotor discs, red at the front) turned to its attitude; spheres
otherwise.
``FrameRenderer`` draws one frame from positions and statuses; the env's
``render_mode="rgb_array"`` uses it directly. Obstacles are drawn static grey and mobile
red, with a trail like the UAVs' in a replay. ``LiveViewer`` shows the same scene (colours,
halos, trails, cameras) live in MuJoCo's passive viewer window (``Window``, which
``python -m mjcorridor.scene view`` uses too); the env's ``render_mode="human"`` uses it,
paced by ``FramePacer``. A window needs a
display: without one, ``NoDisplayError`` says so in one line and names ``rgb_array``.
MuJoCo's viewer shows one window per process (a second crashes it), so while one is open
another is refused with ``WindowOpenError``, one line, before MuJoCo is called.

GL backend of the off-screen frames: when ``MUJOCO_GL`` is not set, EGL is tried first and
OSMesa second, each in a subprocess (a failed GL start cannot be undone inside one process);
the first that works is exported as ``MUJOCO_GL``. If none works, ``GLBackendError`` names
the packages to install. The viewer window always uses GLFW on the display, whatever
``MUJOCO_GL`` says, so off-screen frames (EGL, OSMesa or GLFW) and a window work side by
side in one process.
"""

from __future__ import annotations

import functools
import importlib
import os
import subprocess
import sys
import threading
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import names
from .batch import (
    ARRIVED,
    BREACHED,
    COLLIDED,
    FLYING,
    OBSTACLE,
    TIMEOUT,
    WAITING,
    CorridorBatch,
)
from .cli import GL_OFF, GL_OFFSCREEN, GL_WINDOW, unknown_gl
from .config import EnvConfig
from .networks import Network
from .obstacles import MOBILE, STATIC
from .policies import Policy
from .routes import Route
from .traffic import FlightRecords

GL_BACKENDS = GL_OFFSCREEN
GL_PACKAGES = {"egl": "libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0", "osmesa": "libosmesa6"}
STATUS_RGBA = {FLYING: (1.0, 0.85, 0.1, 1.0), ARRIVED: (0.2, 0.85, 0.3, 1.0),
               COLLIDED: (0.95, 0.15, 0.1, 1.0), BREACHED: (1.0, 0.45, 0.0, 1.0),
               TIMEOUT: (0.55, 0.55, 0.55, 1.0), OBSTACLE: (0.95, 0.1, 0.75, 1.0),
               WAITING: (0.3, 0.5, 1.0, 0.0)}
"""UAV colour (rgba) by status: flying yellow, arrived green, collided red, breached orange,
timeout grey, hit an obstacle magenta; waiting to depart: not drawn (alpha 0, moved out of
view, no halo, no trail). Obstacles: scene.obstacles.OBSTACLE_RGBA (static grey, mobile
red)."""
DESTINATION_RGBA = ((1.0, 0.45, 0.0, 1.0), (0.95, 0.1, 0.65, 1.0), (0.0, 0.85, 0.9, 1.0),
                    (1.0, 0.95, 0.1, 1.0), (0.6, 0.3, 1.0, 1.0), (0.1, 0.85, 0.25, 1.0),
                    (0.95, 0.1, 0.1, 1.0), (1.0, 1.0, 1.0, 1.0))
"""UAV colour (rgba) by destination (color_by="destination": destination d, an index into
``network.destinations``, takes entry d % 8) or by path (color_by="path": path q of
``network.paths``, entry q % 8): orange, magenta, cyan, yellow, violet, green, red, white
(green, the origin discs' colour, comes late).
A network's destination discs are drawn in their destination's colour (color_by
"destination"), so the scene is its own legend."""
DESTINATION_NAMES = ("orange", "magenta", "cyan", "yellow", "violet", "green", "red", "white")
COLOR_BY = ("destination", "path", "status")
"""What a UAV's colour shows (FrameRenderer / LiveViewer ``color_by``); None picks
"destination" on a network and "status" on a route."""
ENDED_GREY, ENDED_MIX = 0.5, 0.7
"""color_by "destination" / "path": an ended UAV (arrived, collided, breached, timed out or
hit an obstacle) is drawn in its colour mixed ENDED_MIX of the way to grey ENDED_GREY
(halo and trail too), so that the flying ones stand out; STATUS_RGBA tells the ends apart."""
HIDDEN_DEPTH = 1.0e4
"""Waiting UAVs are drawn this far below the scene (out of every camera's view)."""
TRAIL_STEPS = 15
TRAIL_WIDTH = 0.06
QUADROTOR_TRAIL_WIDTH = 0.012
"""Trail width behind quadrotors: about an arm's width, so that a trail ending at a
quadrotor does not hide its arms and rotors."""
HALO_SCALE, HALO_ALPHA = 4.0, 0.3
"""In the overview, each UAV also gets a translucent halo HALO_SCALE times its radius, so
that UAVs a few pixels wide stay visible."""
CHANGED_RGBA = (0.1, 0.9, 1.0, 0.9)
"""With a safety filter (config.safety), a ring of this colour (cyan) around each UAV whose
action the filter changed in the step that led to the frame (Recording.changed)."""
RING_SCALE, RING_SEGMENTS = 1.4, 16
"""The ring's radius: RING_SCALE times the halo's (the overview) or times 2 d_safe (other
cameras), drawn as RING_SEGMENTS capsules in the horizontal plane."""
_PROBE = ("import mujoco; r = mujoco.Renderer(mujoco.MjModel.from_xml_string('<mujoco/>'), "
          "8, 8); r.render(); r.close()")


class GLBackendError(RuntimeError, ValueError):
    """No usable OpenGL backend for off-screen rendering. A ValueError too, like
    NoDisplayError: the command-line tools print it as one ``error:`` line."""


class NoDisplayError(RuntimeError, ValueError):
    """No display to open MuJoCo's viewer window on (a headless machine). A RuntimeError,
    and a ValueError too: like a bad argument, the command-line tools print it as one
    ``error:`` line (cli.USAGE_ERRORS)."""


def _install_hint() -> str:
    return (f"install the EGL packages (apt-get install {GL_PACKAGES['egl']}) or OSMesa "
            f"(apt-get install {GL_PACKAGES['osmesa']})")


def _probe(backend: str) -> str | None:
    """None if a renderer starts with MUJOCO_GL=backend in a fresh process, else why not."""
    env = {**os.environ, "MUJOCO_GL": backend}
    try:
        done = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True,
                              text=True, timeout=120)
    except subprocess.TimeoutExpired:
        return "timed out"
    if done.returncode == 0:
        return None
    lines = done.stderr.strip().splitlines()
    return lines[-1] if lines else f"exit status {done.returncode}"


def _check_chosen(chosen: str) -> None:
    """The user's MUJOCO_GL must name a backend MuJoCo knows, have the display it needs,
    and start a renderer: else GLBackendError, one line naming the real cause."""
    if (why := unknown_gl()) is not None or chosen in GL_OFF:
        raise GLBackendError(why or f"MUJOCO_GL={chosen} turns MuJoCo's rendering off")
    if chosen in GL_WINDOW and not (os.environ.get("DISPLAY")
                                          or os.environ.get("WAYLAND_DISPLAY")):
        raise GLBackendError(f"MUJOCO_GL={chosen} draws through a display, and none is set "
                             f"(DISPLAY is empty): use MUJOCO_GL=egl or osmesa for off-screen "
                             f"frames")
    error = _probe(chosen)
    if error is not None:
        hint = f"; {_install_hint()}" if chosen in GL_BACKENDS else ""
        raise GLBackendError(f"MUJOCO_GL={chosen} cannot render ({error}){hint}")


@functools.cache
def gl_backend() -> str:
    """The GL backend to render with: the user's MUJOCO_GL (checked: known, its display
    there, a renderer starts), else the first of egl, osmesa that works (exported as
    MUJOCO_GL). Raises GLBackendError in one line naming the cause (the packages to install
    when none works). Cheap to call early: the answer is kept."""
    chosen = os.environ.get("MUJOCO_GL", "").strip().lower()
    if chosen:
        _check_chosen(chosen)
    else:
        errors = {}
        for backend in GL_BACKENDS:
            errors[backend] = _probe(backend)
            if errors[backend] is None:
                chosen = backend
                break
        else:
            tried = "; ".join(f"MUJOCO_GL={b}: {e}" for b, e in errors.items())
            raise GLBackendError(f"no OpenGL backend for off-screen rendering works ({tried}); "
                                 f"{_install_hint()}")
        os.environ["MUJOCO_GL"] = chosen
    if "mujoco" in sys.modules:
        # mujoco picked its GL context class from MUJOCO_GL when it was imported.
        from mujoco.rendering.classic import gl_context
        if getattr(gl_context, "_MUJOCO_GL", chosen) != chosen:
            importlib.reload(gl_context)
    return chosen


def ended_rgba(rgba: np.ndarray) -> np.ndarray:
    """Colours (..., 4) greyed as an ended UAV's: rgb ENDED_MIX of the way to ENDED_GREY."""
    rgba = np.array(rgba, dtype=np.float64)
    rgba[..., :3] = (1.0 - ENDED_MIX) * rgba[..., :3] + ENDED_MIX * ENDED_GREY
    return rgba


def _indices(values: np.ndarray | None, num_uavs: int, name: str) -> np.ndarray:
    """(N,) integer indices >= 0 (None: all 0, a route's one destination and path)."""
    if values is None:
        return np.zeros(num_uavs, dtype=np.int64)
    values = np.asarray(values)
    if (values.shape != (num_uavs,) or not np.issubdtype(values.dtype, np.integer)
            or (values < 0).any()):
        raise ValueError(f"{name} must be ({num_uavs},) integers >= 0 (batch.{name}[world]), "
                         f"got {values.dtype} {values.shape}")
    return values.astype(np.int64)


def uav_colors(status: np.ndarray, color_by: str = "status",
               destinations: np.ndarray | None = None,
               paths: np.ndarray | None = None) -> np.ndarray:
    """(N, 4) rgba of N UAVs: by status (STATUS_RGBA), or by destination or path
    (DESTINATION_RGBA, ended UAVs greyed by ``ended_rgba``, waiting ones alpha 0 as in
    STATUS_RGBA). destinations, paths: (N,) indices (``batch.destinations[world]``,
    ``batch.path_index[world]``); None: all 0."""
    if color_by not in COLOR_BY:
        raise ValueError(f"color_by must be one of {COLOR_BY}, got {color_by!r}")
    status = np.asarray(status)
    if color_by == "status":
        return np.array([STATUS_RGBA[int(s)] for s in status], dtype=np.float64).reshape(-1, 4)
    key = _indices(destinations if color_by == "destination" else paths, len(status),
                   "destinations" if color_by == "destination" else "path_index")
    rgba = np.asarray(DESTINATION_RGBA, dtype=np.float64)[key % len(DESTINATION_RGBA)]
    ended = (status != FLYING) & (status != WAITING)
    rgba[ended] = ended_rgba(rgba[ended])
    rgba[status == WAITING, 3] = 0.0
    return rgba


def legend(network: Network) -> list[str]:
    """One line per destination of `network`: its number, disc and colour name
    (DESTINATION_RGBA), e.g. ``destination 0 (disc_5): orange``."""
    return [f"destination {d} (disc_{disc}): "
            f"{DESTINATION_NAMES[d % len(DESTINATION_NAMES)]}"
            for d, disc in enumerate(network.destinations)]


def path_legend(network: Network) -> list[str]:
    """One line per path of `network` (color_by="path"): number, corridors and colour."""
    return [f"path {q} (corridors {', '.join(map(str, p.corridors))}): "
            f"{DESTINATION_NAMES[q % len(DESTINATION_NAMES)]}"
            for q, p in enumerate(network.paths)]


def level_attitudes(num_uavs: int) -> np.ndarray:
    """(N, 4) identity quaternions: UAVs level, heading along world x."""
    quats = np.zeros((num_uavs, 4))
    quats[:, 0] = 1.0
    return quats


def unit_quaternions(attitudes: np.ndarray, num_uavs: int) -> np.ndarray:
    """(N, 4) attitudes (w, x, y, z) as unit quaternions; ValueError on a wrong shape, a
    non-finite or a zero quaternion."""
    quats = np.asarray(attitudes, dtype=np.float64)
    if quats.shape != (num_uavs, 4):
        raise ValueError(f"attitudes must be ({num_uavs}, 4) quaternions (w, x, y, z), got "
                         f"{quats.shape}")
    norms = np.linalg.norm(quats, axis=1)
    if not (np.isfinite(norms).all() and (norms > 1e-9).all()):
        bad = int(np.flatnonzero(~(np.isfinite(norms) & (norms > 1e-9)))[0])
        raise ValueError(f"attitudes: the quaternion of {names.uav(bad)} is zero or not "
                         f"finite ({quats[bad].tolist()})")
    return quats / norms[:, None]


class _UAVScene:
    """The visual scene of N UAVs on a route or network (model and data of ``scene.build``
    plus the obstacle bodies) and how a state is drawn in it: positions and colours
    (``color_by``) written into the model, halos and trails added to an
    ``mujoco.MjvScene``."""

    def __init__(self, num_uavs: int, config: EnvConfig | None, camera: str,
                 color_by: str | None = None):
        if camera not in names.CAMERAS:
            raise ValueError(f"camera must be one of {names.CAMERAS}, got {camera!r}")
        if color_by is not None and color_by not in COLOR_BY:
            raise ValueError(f"color_by must be None or one of {COLOR_BY}, got {color_by!r}")
        self.num_uavs, self.config = int(num_uavs), config or EnvConfig()
        self.camera, self._color_by = camera, color_by

    def _build(self, route: Route | Network) -> None:
        import mujoco

        from .scene import add_obstacle_bodies, build
        if not isinstance(route, Route | Network):
            raise ValueError(f"route must be a Route or a Network, got {type(route).__name__}")
        self.route = route
        self.color_by = self._color_by or ("destination" if isinstance(route, Network)
                                           else "status")
        spec = build(route, self.num_uavs, self.config)
        obstacles = self.config.obstacles
        self.obstacle_kinds = np.repeat([STATIC, MOBILE], [obstacles.static, obstacles.mobile])
        if obstacles.count:      # placed on the route so that they leave the extent as is
            add_obstacle_bodies(spec, self.obstacle_kinds,
                                np.tile(route.corridors[0].entry_center, (obstacles.count, 1)),
                                obstacles.radius)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        uavs = [names.uav(i) for i in range(self.num_uavs)]
        self._qpos = np.array([self.model.joint(u).qposadr[0] for u in uavs])
        self._geoms = np.array([self.model.geom(u).id for u in uavs])
        self._mocap = self.model.body(names.SWARM_BODY).mocapid[0]
        ids = [names.obstacle(j) for j in range(obstacles.count)]
        self._obstacle_mocap = np.array([self.model.body(o).mocapid[0] for o in ids], dtype=int)
        self._obstacle_geoms = np.array([self.model.geom(o).id for o in ids], dtype=int)
        self._obstacle_rgba = self.model.geom_rgba[self._obstacle_geoms].copy()
        if isinstance(route, Network) and self.color_by == "destination":
            for d, disc in enumerate(route.destinations):      # the scene is the legend
                site = self.model.site(names.disc(disc))
                site.rgba[:3] = DESTINATION_RGBA[d % len(DESTINATION_RGBA)][:3]

    @property
    def num_obstacles(self) -> int:
        return len(self.obstacle_kinds)

    def _pose(self, positions: np.ndarray, status: np.ndarray, obstacles: np.ndarray | None,
              attitudes: np.ndarray | None = None, destinations: np.ndarray | None = None,
              paths: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Write a state into model and data (validated) and run mj_forward; returns the
        positions, the UAV colours (N, 4) and the obstacle positions as float arrays.
        attitudes: (N, 4) quaternions (w, x, y, z), normalised here; None: level.
        destinations, paths: (N,) indices that color_by "destination" / "path" reads."""
        import mujoco
        positions = np.asarray(positions, dtype=np.float64)
        status = np.asarray(status)
        if positions.shape != (self.num_uavs, 3) or status.shape != (self.num_uavs,):
            raise ValueError(f"positions must be ({self.num_uavs}, 3) and status "
                             f"({self.num_uavs},), got {positions.shape} and {status.shape}")
        quats = level_attitudes(self.num_uavs) if attitudes is None else unit_quaternions(
            attitudes, self.num_uavs)
        m = self.num_obstacles
        if obstacles is not None:
            obstacles = np.asarray(obstacles, dtype=np.float64)
            if obstacles.shape != (m, 3):
                raise ValueError(f"obstacles must be ({m}, 3) (config.obstacles.count), got "
                                 f"{obstacles.shape}")
        hidden = status == WAITING
        self.data.qpos[self._qpos[:, None] + np.arange(3)] = np.where(
            hidden[:, None], (0.0, 0.0, -HIDDEN_DEPTH), positions)
        self.data.qpos[self._qpos[:, None] + np.arange(3, 7)] = quats
        rgba = uav_colors(status, self.color_by, destinations, paths)
        self.model.geom_rgba[self._geoms] = rgba
        if m:
            shown = self._obstacle_rgba.copy()
            if obstacles is None:
                shown[:, 3] = 0.0               # alpha 0: MuJoCo leaves the geom out
            else:
                self.data.mocap_pos[self._obstacle_mocap] = obstacles
            self.model.geom_rgba[self._obstacle_geoms] = shown
        flying = status == FLYING
        self.data.mocap_pos[self._mocap] = positions[flying if flying.any() else slice(None)
                                                     ].mean(axis=0)
        mujoco.mj_forward(self.model, self.data)
        return positions, rgba, obstacles if m else None

    def _decorate(self, scene, positions: np.ndarray, rgba: np.ndarray,
                  trail: np.ndarray | None, obstacles: np.ndarray | None,
                  obstacle_trail: np.ndarray | None, changed: np.ndarray | None = None) -> None:
        """Add the halos (overview camera), trails and the rings of the UAVs in `changed`
        (N,) bool of a posed state to `scene`."""
        radius = HALO_SCALE * self.config.limits.d_safe / 2
        if changed is not None and changed.any():
            ring = RING_SCALE * (radius if self.camera == names.OVERVIEW_CAMERA
                                 else 2 * self.config.limits.d_safe)
            _add_ring(scene, positions[changed & (rgba[:, 3] > 0)], ring, TRAIL_WIDTH)
        if self.camera == names.OVERVIEW_CAMERA:
            _add_halos(scene, positions, rgba, radius)
            if obstacles is not None:
                size = max(self.model.geom_size[self._obstacle_geoms[0], 0], radius)
                _add_halos(scene, obstacles, self._obstacle_rgba, size)
        if trail is not None and len(trail):
            width = (QUADROTOR_TRAIL_WIDTH if self.config.physics.body == "quadrotor"
                     else TRAIL_WIDTH)
            _add_trail(scene, np.concatenate([np.asarray(trail, dtype=np.float64),
                                              positions[None]]), rgba, width)
        if obstacles is not None and obstacle_trail is not None and len(obstacle_trail):
            _add_trail(scene, np.concatenate([np.asarray(obstacle_trail, dtype=np.float64),
                                              obstacles[None]]), self._obstacle_rgba,
                       TRAIL_WIDTH)


def _add_halos(scene, positions: np.ndarray, rgba: np.ndarray, radius: float) -> None:
    """A translucent sphere of `radius` around each of positions (P, 3), in rgba (P, 4)
    (none for an invisible one, alpha 0)."""
    import mujoco
    for i in np.flatnonzero(rgba[:, 3] > 0)[:scene.maxgeom - scene.ngeom]:
        color = np.array([*rgba[i, :3], HALO_ALPHA], dtype=np.float32)
        mujoco.mjv_initGeom(scene.geoms[scene.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE,
                            np.full(3, radius), positions[i], np.eye(3).ravel(), color)
        scene.ngeom += 1


def _add_ring(scene, positions: np.ndarray, radius: float, width: float) -> None:
    """A horizontal ring (CHANGED_RGBA) of `radius` around each of positions (P, 3), made
    of RING_SEGMENTS capsules of radius `width`."""
    import mujoco
    angle = np.linspace(0.0, 2 * np.pi, RING_SEGMENTS + 1)
    circle = radius * np.stack([np.cos(angle), np.sin(angle), np.zeros_like(angle)], axis=-1)
    color = np.array(CHANGED_RGBA, dtype=np.float32)
    for p in positions:
        for a, b in zip(p + circle[:-1], p + circle[1:], strict=True):
            if scene.ngeom >= scene.maxgeom:
                return
            geom = scene.geoms[scene.ngeom]
            mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3),
                                np.zeros(3), np.eye(3).ravel(), color)
            mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, width, a, b)
            scene.ngeom += 1


def _add_trail(scene, path: np.ndarray, rgba: np.ndarray, width: float) -> None:
    """Capsules of radius `width` between consecutive points of path (L+1, P, 3), fading
    towards the past; rgba (P, 4) (none behind an invisible point, alpha 0)."""
    import mujoco
    steps = len(path) - 1
    for t in range(steps):
        for i in np.flatnonzero(rgba[:, 3] > 0):
            a, b = path[t, i], path[t + 1, i]
            if scene.ngeom >= scene.maxgeom or np.linalg.norm(b - a) < 1e-9:
                continue
            color = rgba[i].copy()
            color[3] = 0.8 * (t + 1) / steps
            geom = scene.geoms[scene.ngeom]
            mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3),
                                np.zeros(3), np.eye(3).ravel(), color.astype(np.float32))
            mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, width, a, b)
            scene.ngeom += 1


class FrameRenderer(_UAVScene):
    """Renders frames of N UAVs on the scene of a route or a corridor network, from
    positions and statuses.

    route: a ``Route`` or a ``Network`` (``layout_of(batch)``). width x height: image size
    in pixels (at most 1280 x 720). camera: "overview" (the whole route or network) or
    "tracking" (follows the centroid of the flying UAVs). color_by: "status",
    "destination" or "path" (COLOR_BY; None: "destination" on a network, "status" on a
    route).
    The scene has config.obstacles.count obstacle bodies (static ones first, as in
    CorridorBatch.obstacle_positions); a frame shows them where it is told to.
    Call ``close()`` (or use it as a context manager) to free the GL context.
    """

    def __init__(self, route: Route | Network, num_uavs: int, config: EnvConfig | None = None,
                 width: int = 640, height: int = 480, camera: str = names.OVERVIEW_CAMERA,
                 color_by: str | None = None):
        super().__init__(num_uavs, config, camera, color_by)
        for value, name, top in ((width, "width", 1280), (height, "height", 720)):
            if not isinstance(value, int | np.integer) or not 1 <= value <= top:
                raise ValueError(f"{name} must be an integer in [1, {top}], got {value!r}")
        self.width, self.height = int(width), int(height)
        self._renderer = None
        self._load(route)

    def _load(self, route: Route | Network) -> None:
        backend = gl_backend()
        import mujoco
        self._build(route)
        try:
            self._renderer = mujoco.Renderer(self.model, self.height, self.width)
        except Exception as err:  # each GL backend fails in its own way
            raise GLBackendError(f"MUJOCO_GL={backend} cannot render ({type(err).__name__}: "
                                 f"{str(err).strip().splitlines()[0] if str(err) else ''}); "
                                 f"{_install_hint()}, or set MUJOCO_GL to a backend that "
                                 "works") from err

    def frame(self, positions: np.ndarray, status: np.ndarray, trail: np.ndarray | None = None,
              route: Route | Network | None = None, obstacles: np.ndarray | None = None,
              obstacle_trail: np.ndarray | None = None,
              attitudes: np.ndarray | None = None, destinations: np.ndarray | None = None,
              paths: np.ndarray | None = None, changed: np.ndarray | None = None
              ) -> np.ndarray:
        """An RGB image (height, width, 3) uint8.

        positions: (N, 3) world positions; status: (N,) codes of STATUS_NAMES (the colours
        with color_by "status"; the others hide waiting UAVs and grey ended ones);
        trail: optional (L, N, 3) earlier positions, oldest first, drawn as fading lines;
        route: the route (or network) to show, when it may have changed since the last
        frame (a new episode); the scene is rebuilt only if it is a different object.
        obstacles: (M, 3) obstacle positions (M = config.obstacles.count); None hides them.
        obstacle_trail: optional (L, M, 3) earlier obstacle positions, as trail.
        attitudes: optional (N, 4) quaternions (w, x, y, z), body to world, as
        ``CorridorBatch.attitudes`` (a quadrotor's tilt and heading); None: level.
        destinations, paths: optional (N,) indices into ``network.destinations`` and
        ``network.paths`` (``batch.destinations[world]``, ``batch.path_index[world]``), the
        colours of color_by "destination" and "path"; None: all 0.
        changed: optional (N,) bool, the UAVs whose action the safety filter changed (a
        cyan ring, CHANGED_RGBA, around each one drawn); None: no rings.
        """
        if self._renderer is None:
            raise RuntimeError("FrameRenderer is closed")
        if changed is not None:
            changed = np.asarray(changed)
            if changed.shape != (self.num_uavs,) or changed.dtype != bool:
                raise ValueError(f"changed must be a ({self.num_uavs},) bool array, got "
                                 f"{changed.dtype} {changed.shape}")
        if route is not None and route is not self.route:
            self.close()
            self._load(route)
        positions, rgba, obstacles = self._pose(positions, status, obstacles, attitudes,
                                                destinations, paths)
        self._renderer.update_scene(self.data, self.camera)
        self._decorate(self._renderer.scene, positions, rgba, trail, obstacles, obstacle_trail,
                       changed)
        return self._renderer.render()

    def close(self) -> None:
        """Free the renderer and its GL context (idempotent)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> FrameRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# ------------------------------------------------------------------ live window


_DISPLAY_PROBE = """
import sys
import glfw
glfw.set_error_callback(lambda code, text: print(
    text.decode(errors="replace") if isinstance(text, bytes) else text, file=sys.stderr))
if not glfw.init():
    sys.exit(3)
glfw.window_hint(glfw.VISIBLE, 0)
window = glfw.create_window(8, 8, "probe", None, None)
sys.exit(0 if window else 4)
"""
HEADLESS_HINT = ("on a headless machine use render_mode='rgb_array' (frames from env.render()) "
                 "or write MP4s with eval/render_rollout.py")


@functools.cache
def _probe_display(display: str, wayland: str) -> str | None:
    """None if GLFW opens an OpenGL window on this display in a fresh process (what
    MuJoCo's viewer does), else why not. A failed start in the viewer's own thread would
    leave launch_passive waiting forever, hence the probe."""
    name = display or wayland
    try:
        done = subprocess.run([sys.executable, "-c", _DISPLAY_PROBE], capture_output=True,
                              text=True, timeout=60)
    except subprocess.TimeoutExpired:
        return f"GLFW timed out opening display {name}"
    if done.returncode == 0:
        return None
    lines = [line.strip() for line in done.stderr.strip().splitlines() if line.strip()]
    why = f" ({lines[-1]})" if lines else ""
    if done.returncode == 4:
        return (f"GLFW cannot open an OpenGL window on display {name}{why} (Debian: "
                f"apt-get install libglx-mesa0 libgl1-mesa-dri)")
    return f"GLFW cannot open display {name}{why}"


def display_problem() -> str | None:
    """None when MuJoCo's viewer can open a window here, else why not (one line)."""
    display, wayland = os.environ.get("DISPLAY", ""), os.environ.get("WAYLAND_DISPLAY", "")
    if sys.platform.startswith("linux") and not (display or wayland):
        return "there is no display (DISPLAY is not set)"
    return _probe_display(display, wayland)


def require_display(what: str = "render_mode='human'", hint: str = HEADLESS_HINT) -> None:
    """Raise NoDisplayError (one line: what needs a window, why none opens, `hint`, which
    by default names rgb_array) if no window can open."""
    problem = display_problem()
    if problem is not None:
        raise NoDisplayError(f"{what} opens a MuJoCo viewer window, but {problem}; {hint}")


class WindowOpenError(RuntimeError, ValueError):
    """A MuJoCo viewer window of this process is open already. MuJoCo's passive viewer
    crashes the process (a segfault) when a second one opens beside it, so a second window
    is refused in one line before MuJoCo is called. A RuntimeError and a ValueError, as
    NoDisplayError."""


_OPEN_WINDOWS: list[Window] = []
"""The windows this process opened and has not yet seen closed."""


def require_no_window(what: str = "render_mode='human'") -> None:
    """Raise WindowOpenError (one line naming what needs the window and how to free it) if a
    Window of this process is open (closed by close() or by its user, it no longer is)."""
    _OPEN_WINDOWS[:] = [w for w in _OPEN_WINDOWS if w.is_open()]
    if _OPEN_WINDOWS:
        raise WindowOpenError(
            f"{what} opens a MuJoCo viewer window, but this process has one open already and "
            f"MuJoCo's viewer shows one window per process (a second crashes it); close() the "
            f"env or viewer that owns it first, or use render_mode='rgb_array'")


class Window:
    """MuJoCo's passive viewer (``mujoco.viewer.launch_passive``) on a model.

    camera: the name of a model camera to look through (None: MuJoCo's free camera).
    show_ui: show the viewer's side panels (Tab / Shift+Tab toggle them in the window).
    The window draws what ``sync()`` copies from model and data; change them inside
    ``with window.lock():``. ``user_scn`` takes extra geoms (trails, halos). ``load``
    shows another model and keeps the camera. ``close()`` closes the window and waits for
    the viewer's thread to end. Raises NoDisplayError without a display (what, hint: as
    require_display) and WindowOpenError while another Window of the process is open (one
    window per process: require_no_window).
    """

    def __init__(self, model, data, camera: str | None = None, show_ui: bool = False,
                 what: str = "render_mode='human'", hint: str = HEADLESS_HINT):
        require_display(what, hint)
        self._show_ui, self._what = show_ui, what
        self._launch(model, data)
        if camera is not None:
            self.look_through(camera)

    def _launch(self, model, data) -> None:
        require_no_window(self._what)
        import mujoco.viewer
        self.model, self.data = model, data
        before = set(threading.enumerate())
        self._handle = mujoco.viewer.launch_passive(model, data, show_left_ui=self._show_ui,
                                                    show_right_ui=self._show_ui)
        self._threads = [t for t in threading.enumerate() if t not in before and t.daemon]
        _OPEN_WINDOWS.append(self)

    @property
    def cam(self):
        return self._handle.cam

    @property
    def user_scn(self):
        return self._handle.user_scn

    def look_through(self, camera: str) -> bool:
        """Look through the model camera named `camera`; False if the model has none."""
        import mujoco
        cam_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if cam_id < 0:
            return False
        with self.lock():
            self.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
            self.cam.fixedcamid = cam_id
        return True

    def is_running(self) -> bool:
        """False once the window was closed (by close() or by its user)."""
        return self._handle.is_running()

    def is_open(self) -> bool:
        """True until the window is closed and the viewer's thread has ended."""
        return self._handle.is_running() or any(t.is_alive() for t in self._threads)

    def lock(self):
        return self._handle.lock()

    def sync(self) -> None:
        """Show the current model and data (and user_scn)."""
        self._handle.sync()

    def message(self, text: str | None, detail: str = "") -> None:
        """Show `text` (and `detail` beside it) in the window's top-left corner; None clears."""
        import mujoco
        if text is None:
            self._handle.clear_texts()
        else:
            self._handle.set_texts((mujoco.mjtFontScale.mjFONTSCALE_150,
                                    mujoco.mjtGridPos.mjGRID_TOPLEFT, text, detail))

    def load(self, model, data) -> None:
        """Show `model` and `data` instead (a rebuilt scene), keeping the camera: the same
        model camera (by name) if the new model has it, else the same view point."""
        import mujoco
        mujoco.mj_forward(model, data)   # a passive viewer draws data as it is
        cam, kind = self.cam, mujoco.mjtCamera
        fixed = (self.model.camera(cam.fixedcamid).name
                 if cam.type == kind.mjCAMERA_FIXED and 0 <= cam.fixedcamid < self.model.ncam
                 else None)
        view = (int(cam.type), cam.trackbodyid, cam.lookat.copy(), cam.distance, cam.azimuth,
                cam.elevation, cam.orthographic)
        sim = self._handle._get_sim() if hasattr(self._handle, "_get_sim") else None
        if sim is not None and hasattr(sim, "load"):
            sim.load(model, data, "")           # the same window; returns once it is shown
            self.model, self.data = model, data
        else:                                   # no such API (or closed): a new window
            self.close()
            self._launch(model, data)
        cam = self.cam
        camera_id = -1 if fixed is None else mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA,
                                                               fixed)
        with self.lock():
            (cam.type, cam.trackbodyid, cam.lookat[:], cam.distance, cam.azimuth, cam.elevation,
             cam.orthographic) = view
            if camera_id >= 0:
                cam.fixedcamid = camera_id
            elif cam.type == kind.mjCAMERA_FIXED or (cam.type == kind.mjCAMERA_TRACKING
                                                     and cam.trackbodyid >= model.nbody):
                cam.type = kind.mjCAMERA_FREE

    def close(self, timeout: float = 10.0) -> None:
        """Close the window and wait (up to timeout s) for the viewer thread (idempotent)."""
        self._handle.close()
        for thread in self._threads:
            thread.join(timeout)
        self._threads = [t for t in self._threads if t.is_alive()]
        if not self.is_open() and self in _OPEN_WINDOWS:
            _OPEN_WINDOWS.remove(self)


class LiveViewer(_UAVScene):
    """Shows N UAVs on a route or network live in MuJoCo's viewer, drawn as FrameRenderer
    draws them (colours by color_by, halos in the overview, trails, the "overview" or
    "tracking" camera).

    ``show()`` takes a state like ``FrameRenderer.frame`` and returns False (drawing
    nothing) once the window was closed by its user. Raises NoDisplayError without a
    display and WindowOpenError while another window of the process is open (MuJoCo's
    viewer shows one per process). ``close()`` closes the window and ends its thread.
    """

    def __init__(self, route: Route | Network, num_uavs: int, config: EnvConfig | None = None,
                 camera: str = names.OVERVIEW_CAMERA, show_ui: bool = False,
                 color_by: str | None = None):
        super().__init__(num_uavs, config, camera, color_by)
        require_display()
        require_no_window()
        self._build(route)
        self.window = Window(self.model, self.data, camera, show_ui)

    def show(self, positions: np.ndarray, status: np.ndarray, trail: np.ndarray | None = None,
             route: Route | Network | None = None, obstacles: np.ndarray | None = None,
             obstacle_trail: np.ndarray | None = None,
             attitudes: np.ndarray | None = None, destinations: np.ndarray | None = None,
             paths: np.ndarray | None = None) -> bool:
        """Draw a state in the window (arguments as FrameRenderer.frame); False if closed."""
        if not self.window.is_running():
            return False
        if route is not None and route is not self.route:
            self._build(route)
            self.window.load(self.model, self.data)
        with self.window.lock():
            positions, rgba, obstacles = self._pose(positions, status, obstacles, attitudes,
                                                    destinations, paths)
            scene = self.window.user_scn
            scene.ngeom = 0
            self._decorate(scene, positions, rgba, trail, obstacles, obstacle_trail)
        self.window.sync()
        return True

    def is_running(self) -> bool:
        return self.window.is_running()

    def close(self) -> None:
        """Close the window and end the viewer's thread (idempotent)."""
        self.window.close()

    def __enter__(self) -> LiveViewer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class FramePacer:
    """Sleeps so that successive ``wait()`` calls return at most `fps` times a second."""

    def __init__(self, fps: float):
        self.period = 1.0 / float(fps)
        self._next = 0.0

    def wait(self) -> None:
        now = time.perf_counter()
        if now < self._next:
            time.sleep(self._next - now)
            now = self._next
        self._next = now + self.period


# ------------------------------------------------------------------ record, then replay


@dataclass(frozen=True)
class Recording:
    """One world's episode: the state after reset and after every step.

    positions: (T+1, N, 3) world positions; status: (T+1, N) int8; flight_steps: (N,)
    steps each UAV flew (its travel time in steps once it arrived). obstacle_positions:
    (T+1, M, 3) (None: no obstacles, M = 0); obstacle_kinds: (M,) STATIC or MOBILE.
    attitudes: (T+1, N, 4) UAV quaternions (w, x, y, z) of ``CorridorBatch.attitudes``
    (None: level throughout). flights: the traffic.FlightRecords of the flights that ended
    (a batch with traffic; None without). route: the Route, or the Network of a batch on
    corridor networks (``layout_of``). destinations, paths: (N,) each UAV's destination
    and path (``batch.destinations``, ``batch.path_index``; all 0 on a route; None: not
    recorded). changed: (T+1, N) bool, the UAVs whose action the safety filter changed in
    the step that led to state t (``info["safety"]["changed"]``; none at t = 0; None: the
    batch flies no filter).
    """

    route: Route | Network
    positions: np.ndarray
    status: np.ndarray
    flight_steps: np.ndarray
    obstacle_positions: np.ndarray | None = None
    obstacle_kinds: np.ndarray | None = None
    attitudes: np.ndarray | None = None
    flights: FlightRecords | None = None
    destinations: np.ndarray | None = None
    paths: np.ndarray | None = None
    changed: np.ndarray | None = None

    @property
    def steps(self) -> int:
        return len(self.positions) - 1


def layout_of(batch: CorridorBatch, world: int = 0) -> Route | Network:
    """What a world of `batch` flies, as a renderer takes it: its Network on a corridor
    network (``batch.networks``: fixed or drawn per episode), else its Route."""
    return batch.networks[world] if batch.own_paths is not None else batch.routes[world]


class Recorder:
    """Copies one world's state out of a CorridorBatch each time ``record()`` is called."""

    def __init__(self, batch: CorridorBatch, world: int = 0):
        self.batch, self.world = batch, world
        self._positions: list[np.ndarray] = []
        self._status: list[np.ndarray] = []
        self._obstacles: list[np.ndarray] = []
        self._attitudes: list[np.ndarray] = []
        self._changed: list[np.ndarray] = []

    def record(self, info: dict | None = None) -> None:
        """Copy the state; `info`: the step's (its safety filter's changed UAVs), None
        after a reset."""
        changed = np.zeros(self.batch.num_uavs, dtype=bool)
        if info is not None and "safety" in info:
            changed = info["safety"]["changed"][self.world].copy()
        self._changed.append(changed)
        self._positions.append(self.batch.positions[self.world].copy())
        self._attitudes.append(self.batch.attitudes[self.world].copy())
        self._status.append(self.batch.status[self.world].copy())
        self._obstacles.append(self.batch.obstacle_positions[self.world].copy())

    def recording(self, flights: FlightRecords | None = None) -> Recording:
        kinds, batch = self.batch.obstacle_kinds, self.batch
        return Recording(layout_of(batch, self.world), np.stack(self._positions),
                         np.stack(self._status),
                         batch.flight_steps[self.world].copy(),
                         np.stack(self._obstacles) if len(kinds) else None,
                         np.array(kinds) if len(kinds) else None, np.stack(self._attitudes),
                         flights, batch.destinations[self.world].copy(),
                         batch.path_index[self.world].copy(),
                         np.stack(self._changed) if batch.config.safety.mode != "none"
                         else None)


def rollout(batch: CorridorBatch, policy: Policy, seed: int | None = None,
            max_steps: int | None = None, deterministic: bool = True,
            progress: bool = False) -> Recording:
    """Run one episode of `batch` (auto_reset off) with `policy` and record world 0.

    policy: has ``act(obs, deterministic) -> actions (B, N, 3)``. Stops when no UAV of
    world 0 flies or waits to depart (continuous traffic: at its horizon) or after
    `max_steps` steps (default Limits.t_max).
    """
    if batch.auto_reset:
        raise ValueError("rollout needs a CorridorBatch with auto_reset=False")
    from tqdm import tqdm
    max_steps = batch.config.limits.t_max if max_steps is None else max_steps
    obs, _ = batch.reset(seed)
    recorder = Recorder(batch)
    recorder.record()
    flights = []
    with tqdm(total=max_steps, desc="rollout", unit="step", disable=not progress) as bar:
        for _ in range(max_steps):
            if not ((batch.status[0] == FLYING) | (batch.status[0] == WAITING)).any():
                break
            obs, *_, info = batch.step(policy.act(obs, deterministic))
            recorder.record(info)
            if "flights" in info:
                flights.append(info["flights"])
            bar.update()
    return recorder.recording(FlightRecords.concatenate(flights)
                              if batch.config.traffic.staggered else None)


def recorded_frame(recording: Recording, renderer: FrameRenderer, t: int,
                   trail: int = TRAIL_STEPS) -> np.ndarray:
    """The frame (H, W, 3) uint8 of recorded state t (UAVs turned to their recorded
    attitudes), with the last `trail` steps as trails (obstacles' too)."""
    past = slice(max(0, t - trail), t)
    obstacles = recording.obstacle_positions
    if obstacles is not None and renderer.num_obstacles != obstacles.shape[1]:
        raise ValueError(f"the recording has {obstacles.shape[1]} obstacles, the renderer "
                         f"{renderer.num_obstacles} (build it with the batch's config)")
    if obstacles is not None and not np.array_equal(recording.obstacle_kinds,
                                                    renderer.obstacle_kinds):
        raise ValueError("the recording's obstacle kinds differ from the renderer's")
    return renderer.frame(recording.positions[t], recording.status[t],
                          flight_trail(recording.positions[past], recording.status[past]),
                          recording.route,
                          None if obstacles is None else obstacles[t],
                          None if obstacles is None else obstacles[past],
                          None if recording.attitudes is None else recording.attitudes[t],
                          recording.destinations, recording.paths,
                          None if recording.changed is None else recording.changed[t])


def flight_trail(positions: np.ndarray, status: np.ndarray) -> np.ndarray:
    """The trail (L, N, 3) of recorded positions with each UAV's points before its last
    wait in it replaced by the point of that wait (its spawn point), so that a slot's trail
    starts where its current flight departed, not on its previous flight."""
    waited = status == WAITING                                           # (L, N)
    if not waited.any():
        return positions
    last = len(waited) - 1 - np.argmax(waited[::-1], axis=0)              # (N,)
    last = np.where(waited.any(axis=0), last, -1)
    before = np.arange(len(waited))[:, None] < last[None, :]
    start = positions[np.maximum(last, 0), np.arange(positions.shape[1])]   # (N, 3)
    return np.where(before[..., None], start[None], positions)


def replay(recording: Recording, renderer: FrameRenderer,
           trail: int = TRAIL_STEPS) -> Iterator[np.ndarray]:
    """Frames (H, W, 3) uint8 of every recorded state, in order."""
    for t in range(recording.steps + 1):
        yield recorded_frame(recording, renderer, t, trail)


def write_mp4(frames: Iterable[np.ndarray], path: str | Path, fps: float = 10.0) -> int:
    """Encode frames as H.264 MP4 (imageio-ffmpeg). Width and height must be even.
    Returns the number of frames written."""
    import imageio.v2 as imageio
    count = 0
    with imageio.get_writer(str(path), fps=fps, codec="libx264", macro_block_size=2,
                            pixelformat="yuv420p") as writer:
        for frame in frames:
            writer.append_data(frame)
            count += 1
    return count
