"""Every MJCF name that Python code reads or writes, in one place.

A UAV i is the body ``uav_i`` with a free joint and a sphere geom of the same name.
Corridor k is the mesh and the geom ``corridor_k``; its parameters are the custom
elements ``corridor_k_<field>`` (a text for ``type``, numerics for the rest). The discs
between corridors are the sites ``disc_0 .. disc_K``: disc k is corridor k's entry, disc K
the route's final exit. Obstacle j is the mocap body ``obstacle_j`` with a sphere geom of
the same name (the static ones first, as in ``obstacles.ObstacleState``); a scene stores a
static obstacle's home point as the numeric ``obstacle_j_home`` and the obstacle settings
(``ObstacleConfig``) as the numerics ``obstacles_<field>`` (``OBSTACLES_FIELDS``).

The status codes of a UAV slot live here too, with their names (``STATUS_NAMES[code]``),
so that every module and file format spells them the same way.
"""

from __future__ import annotations

FLYING, ARRIVED, COLLIDED, BREACHED, TIMEOUT, OBSTACLE, WAITING = range(7)
STATUS_NAMES = ("flying", "arrived", "collided", "breached", "timeout", "obstacle", "waiting")
"""Name of each status code (CorridorBatch.status): flying; ended by arrival, collision,
breach, the step limit or an obstacle hit; waiting to depart (TrafficConfig: due or not yet
due, parked out of reach, never observed, no reward). New codes are appended."""

OVERVIEW_CAMERA = "overview"
TRACKING_CAMERA = "tracking"
CAMERAS = (OVERVIEW_CAMERA, TRACKING_CAMERA)
SWARM_BODY = "swarm"
"""Mocap body kept at the centroid of the flying UAVs; it carries the tracking camera."""
FLOOR = "floor"
SUN = "sun"
FILL_LIGHT = "fill"
GRID_TEXTURE = "grid"
GRID_MATERIAL = "grid"
UAV_MATERIAL = "uav"
SKY_TEXTURE = "sky"

CYLINDER_TYPE = "cylinder"
TORUS_TYPE = "torus"
CORRIDOR_FIELDS = {
    CYLINDER_TYPE: (("anchor", 3), ("direction", 3), ("radius", 1), ("length", 1)),
    TORUS_TYPE: (("anchor", 3), ("axis", 3), ("begin", 3), ("end", 3), ("radius", 1)),
}
"""Per corridor type: the custom numerics that hold its parameters, with their sizes."""

OBSTACLE_HOME = "home"
"""The one field of a static obstacle in a scene: its home point (3 numbers)."""
OBSTACLES_FIELDS = ("mobile", "radius", "clearance", "jitter", "speed_min", "speed_max",
                    "margin")
"""The ObstacleConfig fields a scene stores, one number each, as ``obstacles_<field>``;
ObstacleConfig.static is the number of ``obstacle_j_home`` numerics."""

UAV_PREFIX = "uav_"
CORRIDOR_PREFIX = "corridor_"
OBSTACLE_PREFIX = "obstacle_"
OBSTACLES_PREFIX = "obstacles_"


def uav(i: int) -> str:
    """Body, free joint and sphere geom of UAV i."""
    return f"{UAV_PREFIX}{i}"


def corridor(k: int) -> str:
    """Mesh and geom of corridor k (also the name used in error messages)."""
    return f"{CORRIDOR_PREFIX}{k}"


def corridor_field(k: int, field: str) -> str:
    """Custom text (``type``) or numeric (every other field) of corridor k."""
    return f"{CORRIDOR_PREFIX}{k}_{field}"


def obstacle(j: int) -> str:
    """Mocap body and sphere geom of obstacle j (also the name used in error messages)."""
    return f"{OBSTACLE_PREFIX}{j}"


def obstacle_field(j: int, field: str) -> str:
    """Custom numeric of static obstacle j (``home``)."""
    return f"{OBSTACLE_PREFIX}{j}_{field}"


def obstacles_field(field: str) -> str:
    """Custom numeric of one of the scene's obstacle settings (OBSTACLES_FIELDS)."""
    return f"{OBSTACLES_PREFIX}{field}"


def disc(j: int) -> str:
    """Site of disc j: the entry of corridor j (j = K: the exit of the last corridor)."""
    return f"disc_{j}"


def mesh_file(k: int) -> str:
    """File name of corridor k's tube mesh inside the scene's mesh folder."""
    return f"{CORRIDOR_PREFIX}{k}.obj"
