"""MJCF corridor scenes that people can look at, edit and load.

``build`` makes the scene of a route, or of a corridor network, as an ``mujoco.MjSpec``
(meshes in memory); ``save`` writes it as XML plus mesh files; ``load_route`` reads an
(edited) file back into a ``Route``, refusing bad parameters and stale meshes with a
one-line ``ValueError``; ``read_layout`` gives a ``Route`` or, where the file stores a
network graph (``scene.network``), a ``networks.Network``;
``read_body`` says whether it draws its UAVs as spheres or quadrotors; ``load_scene`` also
returns its obstacles (``scene.obstacles``: fixed static obstacles and
the settings of the mobile ones, or None) next to its route or network. The corridor,
graph and obstacle parameters in the XML's ``<custom>`` section are the source of truth.

Command line: ``python -m mjcorridor.scene {build,check,regen} ...`` (see ``--help``).
"""

from .files import (
    load_route,
    load_scene,
    read_body,
    read_layout,
    read_obstacles,
    read_route,
    regen,
    save,
    scene_uavs,
    stale_meshes,
)
from .mjcf import add_obstacle_bodies, build, corridor_fields, params_hash, route_bounds, tube_mesh
from .obstacles import SceneObstacles

__all__ = ["SceneObstacles", "add_obstacle_bodies", "build", "corridor_fields", "load_route",
           "load_scene", "params_hash", "read_body", "read_layout", "read_obstacles",
           "read_route", "regen", "route_bounds", "save", "scene_uavs", "stale_meshes",
           "tube_mesh"]
