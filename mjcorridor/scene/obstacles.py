"""Obstacles in scene files: fixed static obstacles plus the settings of the mobile ones.

A scene stores

- ``obstacle_j_home`` (3 numbers) for each static obstacle j = 0 .. S-1: where it sits,
  in every episode (its jitter, if any, is about that point). It must lie inside a
  corridor of the route and at least ``obstacles_clearance`` from the centre of the
  route's first entry disc, where the UAVs spawn (what ``obstacles.draw`` guarantees).
- ``obstacles_<field>`` (one number each, ``names.OBSTACLES_FIELDS``): ``mobile`` (the
  count) and the ``ObstacleConfig`` settings ``radius``, ``clearance``, ``jitter``,
  ``speed_min``, ``speed_max``, ``margin``. A setting left out takes ObstacleConfig's
  default.

Why fixed static obstacles and drawn mobile ones: a scene is a concrete layout that people
look at, edit and fly, like its fixed route. A static obstacle is a point of that layout:
moving it in the file moves it in every episode and in every viewer, and its position can
be checked (in a corridor, clear of the spawn). A mobile obstacle has no fixed place: it
crosses the route's box between random waypoints, so the scene keeps its settings and
every episode draws its start, waypoints and speeds (the bodies in the file show one such
start, drawn with EXAMPLE_SEED, for looking at). Everything else in EnvConfig (rewards,
observation) comes from the caller, as for a scene without obstacles.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from .. import names
from ..config import ObstacleConfig
from ..geometry import FloatArray
from ..networks import Network, PackedNetworks
from ..obstacles import MOBILE, STATIC, ObstacleState, draw
from ..routes import PackedRoutes, Route

EXAMPLE_SEED = 0
"""Seed of the example mobile starts shown in a scene file (build and regen agree)."""
POINT_RADIUS = 0.2
"""Radius of the sphere that shows a point obstacle (ObstacleConfig.radius = 0)."""
STATIC_RGBA = (0.35, 0.35, 0.38, 1.0)
MOBILE_RGBA = (0.85, 0.05, 0.05, 1.0)
OBSTACLE_RGBA = {STATIC: STATIC_RGBA, MOBILE: MOBILE_RGBA}
"""Obstacle colour by kind: static grey, mobile red."""


@dataclass(frozen=True)
class SceneObstacles:
    """The obstacles of a scene.

    config: the ObstacleConfig (static = the number of fixed static obstacles).
    homes: (S, 3) the static obstacles' home points. corridors: (S,) the index of the
    corridor holding each.
    """

    config: ObstacleConfig
    homes: FloatArray
    corridors: np.ndarray

    def pin(self, state: ObstacleState, worlds: np.ndarray) -> None:
        """Put the static obstacles of `worlds` (rows of a state just drawn by
        obstacles.draw) at the scene's home points; mobile ones stay as drawn."""
        s = self.config.static
        if not s:
            return
        rows = np.asarray(worlds)[:, None]
        cols = np.arange(s)
        state.home[rows, cols] = state.positions[rows, cols] = self.homes
        state.waypoint[rows, cols] = self.homes
        state.velocities[rows, cols] = 0.0
        state.speed[rows, cols] = 0.0
        state.corridor[rows, cols] = self.corridors

    def kinds(self) -> np.ndarray:
        """(M,) STATIC or MOBILE of every obstacle, static ones first."""
        return np.repeat([STATIC, MOBILE], [self.config.static, self.config.mobile])

    def example_positions(self, route: Route | Network) -> FloatArray:
        """(M, 3) what the scene file shows: the static homes, then a start of each mobile
        obstacle drawn with EXAMPLE_SEED (in the box of all the corridors of a route or a
        network)."""
        if not self.config.mobile:
            return self.homes.reshape(-1, 3).copy()
        packed = packed_corridors(route)
        # drawn without the static ones: their homes are fixed, and the example stays put
        # when a static obstacle is edited
        mobile_only = ObstacleConfig(**{**_settings(self.config), "mobile": self.config.mobile})
        state = ObstacleState.empty(1, mobile_only)
        draw(state, np.array([0]), packed, np.random.default_rng(EXAMPLE_SEED))
        return np.concatenate([self.homes.reshape(-1, 3), state.positions[0]])


def packed_corridors(layout: Route | Network) -> PackedRoutes:
    """One world's corridor table of a route or a network, as the batch packs it (what
    obstacles.draw draws on)."""
    if isinstance(layout, Network):
        return PackedNetworks.of([layout]).corridors
    table = PackedRoutes(1, len(layout))
    table.set_route(np.array([0]), layout)
    return table


def _settings(config: ObstacleConfig) -> dict:
    """The ObstacleConfig fields a scene stores, by name."""
    return {f: getattr(config, f) for f in names.OBSTACLES_FIELDS}


def from_state(config: ObstacleConfig, state: ObstacleState, world: int = 0) -> SceneObstacles:
    """The scene obstacles of one world of a drawn state: its static homes fixed."""
    s = config.static
    return SceneObstacles(config, state.home[world, :s].copy(),
                          state.corridor[world, :s].astype(np.int64))


def param_elements(obstacles: SceneObstacles) -> list[tuple[str, list[float]]]:
    """(custom numeric name, values) of a scene's obstacles, in reading order (the count
    ``mobile`` as an int)."""
    out = [(names.obstacles_field(f), [int(v) if f == "mobile" else float(v)])
           for f, v in _settings(obstacles.config).items()]
    out += [(names.obstacle_field(j, names.OBSTACLE_HOME), [float(x) for x in home])
            for j, home in enumerate(obstacles.homes)]
    return out


PARAMS_COMMENT = """
    Obstacles: obstacle_j_home = where static obstacle j sits in every episode (inside a
    corridor, at least obstacles_clearance from the first entry disc centre; add or remove
    obstacle_j_home numerics to change how many, numbered from 0). obstacles_<field> = the
    ObstacleConfig settings: mobile (how many mobile obstacles; every episode draws their
    starts, waypoints and speeds, the bodies here show one start), radius, clearance,
    jitter, speed_min, speed_max, margin. Run regen after editing, to move the bodies.
  """


def parse_numbers(name: str, field: str, text: str | None, size: int) -> np.ndarray:
    """`size` finite numbers from an MJCF text field; ValueError naming the element and field."""
    tokens = (text or "").split()
    if len(tokens) != size:
        raise ValueError(f"{name}: field '{field}' needs {size} number(s), got {len(tokens)}")
    try:
        values = np.array([float(t) for t in tokens])
    except ValueError:
        raise ValueError(f"{name}: field '{field}' is not numeric: {text.strip()!r}") from None
    if not np.all(np.isfinite(values)):
        raise ValueError(f"{name}: field '{field}' must be finite, got {text.strip()!r}")
    return values


def _config(numerics: dict[str, str], static: int) -> ObstacleConfig:
    name = names.OBSTACLES_PREFIX.rstrip("_")
    extra = sorted(n[len(names.OBSTACLES_PREFIX):] for n in numerics
                   if n.startswith(names.OBSTACLES_PREFIX)
                   and n[len(names.OBSTACLES_PREFIX):] not in names.OBSTACLES_FIELDS)
    if extra:
        raise ValueError(f"{name}: field '{extra[0]}' is unknown (fields: "
                         f"{', '.join(names.OBSTACLES_FIELDS)})")
    values: dict = {}
    for field in names.OBSTACLES_FIELDS:
        text = numerics.get(names.obstacles_field(field))
        if text is None:
            continue
        value = float(parse_numbers(name, field, text, 1)[0])
        if field == "mobile":
            if value < 0 or value != math.floor(value):
                raise ValueError(f"{name}: field 'mobile' must be a non-negative integer "
                                 f"(a count), got {text.strip()}")
            value = int(value)
        values[field] = value
    try:
        return ObstacleConfig(static=static, **values)
    except ValueError as err:
        message = str(err)
        match = re.search(r"ObstacleConfig\.(\w+)", message)
        field = match.group(1) if match else "mobile"
        raise ValueError(f"{name}: field '{field}': "
                         f"{message.replace('ObstacleConfig.', names.OBSTACLES_PREFIX)}"
                         ) from None


def read(numerics: dict[str, str], route: Route | Network) -> SceneObstacles | None:
    """The scene obstacles in a scene's custom numerics (name -> data), validated against
    `route` (or a network: a static obstacle in any of its corridors, clear of its
    corridor_0's entry disc centre, as obstacles.draw places them); None when the scene has
    no obstacle numerics. Raises a one-line ValueError naming the obstacle (``obstacle_j``
    or ``obstacles``) and the field."""
    pattern = re.compile(rf"{names.OBSTACLE_PREFIX}(\d+)_(\w+)")
    found: dict[int, dict[str, str]] = {}
    for key, text in numerics.items():
        match = pattern.fullmatch(key or "")
        if match:
            found.setdefault(int(match.group(1)), {})[match.group(2)] = text
    has_settings = any((key or "").startswith(names.OBSTACLES_PREFIX) for key in numerics)
    if not found and not has_settings:
        return None
    static = max(found) + 1 if found else 0
    homes = np.zeros((static, 3))
    corridors = np.zeros(static, dtype=np.int64)
    config = _config(numerics, static)
    origin = np.asarray(route.corridors[0].entry_center, dtype=float)
    for j in range(static):
        name, entry = names.obstacle(j), found.get(j, {})
        unknown = sorted(set(entry) - {names.OBSTACLE_HOME})
        if unknown:
            raise ValueError(f"{name}: field '{unknown[0]}' is unknown (a static obstacle "
                             f"has the field '{names.OBSTACLE_HOME}' only)")
        if names.OBSTACLE_HOME not in entry:
            raise ValueError(f"{name}: field '{names.OBSTACLE_HOME}' is missing (custom "
                             f"numeric {names.obstacle_field(j, names.OBSTACLE_HOME)}; "
                             "static obstacles are numbered from 0 without gaps)")
        home = parse_numbers(name, names.OBSTACLE_HOME, entry[names.OBSTACLE_HOME], 3)
        inside = [k for k, c in enumerate(route.corridors) if bool(c.contains(home))]
        if not inside:
            raise ValueError(f"{name}: field '{names.OBSTACLE_HOME}' = "
                             f"{' '.join(f'{x:.6g}' for x in home)} lies outside every "
                             "corridor of the route")
        gap = float(np.linalg.norm(home - origin))
        if gap < config.clearance:
            raise ValueError(f"{name}: field '{names.OBSTACLE_HOME}' is {gap:.4g} from the "
                             f"first entry disc centre, within obstacles_clearance = "
                             f"{config.clearance:g} (where the UAVs spawn)")
        homes[j], corridors[j] = home, inside[0]
    return SceneObstacles(config, homes, corridors)


def describe(obstacles: SceneObstacles) -> list[str]:
    """One line for the settings, then one per static obstacle."""
    settings = " ".join(f"{f}={v:.6g}" for f, v in _settings(obstacles.config).items())
    lines = [f"{'obstacles':<12} {'settings':<8} {settings}"]
    for j, (home, k) in enumerate(zip(obstacles.homes, obstacles.corridors, strict=True)):
        lines.append(f"{names.obstacle(j):<12} {'static':<8} "
                     f"home={','.join(f'{x:.6g}' for x in home)}  (in {names.corridor(int(k))})")
    return lines

