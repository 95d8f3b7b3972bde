"""Every MJCF name that Python code reads or writes, in one place.

A UAV i is the body ``uav_i`` with a free joint and a sphere geom of the same name.
Corridor k is the mesh and the geom ``corridor_k``; its parameters are the custom
elements ``corridor_k_<field>`` (a text for ``type``, numerics for the rest). The discs
between corridors are the sites ``disc_0 .. disc_K``: disc k is corridor k's entry, disc K
the route's final exit.
"""

from __future__ import annotations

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

UAV_PREFIX = "uav_"
CORRIDOR_PREFIX = "corridor_"


def uav(i: int) -> str:
    """Body, free joint and sphere geom of UAV i."""
    return f"{UAV_PREFIX}{i}"


def corridor(k: int) -> str:
    """Mesh and geom of corridor k (also the name used in error messages)."""
    return f"{CORRIDOR_PREFIX}{k}"


def corridor_field(k: int, field: str) -> str:
    """Custom text (``type``) or numeric (every other field) of corridor k."""
    return f"{CORRIDOR_PREFIX}{k}_{field}"


def disc(j: int) -> str:
    """Site of disc j: the entry of corridor j (j = K: the exit of the last corridor)."""
    return f"disc_{j}"


def mesh_file(k: int) -> str:
    """File name of corridor k's tube mesh inside the scene's mesh folder."""
    return f"{CORRIDOR_PREFIX}{k}.obj"
