"""Routes: chains of corridors that share their discs exactly, and their packed arrays.

``make_route`` draws a route as the paper does (section III, curriculum) from a letter
spec (``"cttc"``) or a corridor count. ``PackedRoutes`` holds the routes of B worlds as
``(B, K, ...)`` arrays so that the current corridor of every UAV of every world is measured
in one vectorised call (``PackedRoutes.local`` then ``measure``). numpy only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .config import CorridorSampling
from .geometry import (
    CYLINDER,
    KIND_LETTERS,
    TORUS,
    Corridor,
    Cylinder,
    FloatArray,
    PartialTorus,
    cylinder_progress,
    cylinder_wall_distance,
    torus_angle,
    torus_progress,
    torus_wall_distance,
)

DISC_TOLERANCE = 1e-6


@dataclass(frozen=True)
class Route:
    """A one-way chain of corridors; corridor k's exit disc is corridor k+1's entry disc."""

    corridors: tuple[Corridor, ...]

    def __post_init__(self) -> None:
        if not self.corridors:
            raise ValueError("a route needs at least one corridor")
        for k, (a, b) in enumerate(zip(self.corridors, self.corridors[1:], strict=False)):
            gap = np.linalg.norm(a.exit_center - b.entry_center)
            turn = np.linalg.norm(a.exit_normal - b.entry_normal)
            if gap > DISC_TOLERANCE or turn > DISC_TOLERANCE:
                raise ValueError(f"corridor_{k + 1}: entry disc does not meet the exit disc of "
                                 f"corridor_{k} (centre gap {gap:.3g}, normal gap {turn:.3g})")
            if abs(a.radius - b.radius) > DISC_TOLERANCE:
                raise ValueError(f"corridor_{k + 1}: radius {b.radius:g} differs from "
                                 f"corridor_{k}'s {a.radius:g}, so the discs do not match")

    @property
    def spec(self) -> str:
        return "".join(c.letter for c in self.corridors)

    def __len__(self) -> int:
        return len(self.corridors)


def parse_spec(spec: str | int, rng: np.random.Generator) -> str:
    """Letters of a route: checked if given as a string, drawn at random for an int."""
    if isinstance(spec, bool) or not isinstance(spec, str | int | np.integer):
        raise ValueError(f"route must be a string of 'c'/'t' letters or a corridor count, "
                         f"got {spec!r}")
    if isinstance(spec, str):
        if not spec:
            raise ValueError("route '' is empty: give letters like 'cttc'")
        bad = sorted(set(spec) - set(KIND_LETTERS))
        if bad:
            raise ValueError(f"unknown corridor letter {bad[0]!r} in route {spec!r} "
                             "(use 'c' for a cylinder, 't' for a torus)")
        return spec
    if spec < 1:
        raise ValueError(f"route corridor count must be >= 1, got {spec}")
    return "".join(rng.choice(["c", "t"], size=int(spec)))


def make_route(spec: str | int, *, rng: np.random.Generator, difficulty: float = 1.0,
               test: bool = False, sampling: CorridorSampling | None = None) -> Route:
    """Draw a route.

    spec: letters (``"cttc"``) or a corridor count (types drawn at random).
    difficulty: the curriculum's zeta in (0, 1]: cylinder length U(l_min, l_min + dl*zeta),
      torus entry angle mu = pi/2 * U(0.9 - zeta, 1 - zeta).
    test: the paper's test routes: quarter tori (mu = 0) and l = l_min + dl.
    """
    if not (0.0 < difficulty <= 1.0):
        raise ValueError(f"difficulty must be in (0, 1], got {difficulty!r}")
    s = sampling or CorridorSampling()
    letters = parse_spec(spec, rng)
    center = np.array([0.0, 0.0, s.altitude])
    normal = np.array([1.0, 0.0, 0.0])
    corridors: list[Corridor] = []
    for letter in letters:
        if letter == "c":
            length = s.l_min + s.dl if test else rng.uniform(s.l_min, s.l_min + s.dl * difficulty)
            corridor: Corridor = Cylinder(center + 0.5 * length * normal, normal, s.radius, length)
        else:
            major = rng.uniform(s.major_min, s.major_max)
            mu = 0.0 if test else 0.5 * np.pi * rng.uniform(0.9 - difficulty, 1.0 - difficulty)
            corridor = bend(center, normal, major, 0.5 * np.pi - mu, rng.uniform(0, 2 * np.pi),
                            s.radius)
        corridors.append(corridor)
        center, normal = corridor.exit_center, corridor.exit_normal
    return Route(tuple(corridors))


def bend(center: FloatArray, normal: FloatArray, major: float, arc: float, roll: float,
         radius: float) -> PartialTorus:
    """The torus entered at disc (center, normal) that turns by `arc` towards the direction
    at angle `roll` about the normal."""
    side = np.cross(normal, [0.0, 0.0, 1.0])
    if np.linalg.norm(side) < 1e-9:
        side = np.cross(normal, [1.0, 0.0, 0.0])
    side /= np.linalg.norm(side)
    up = np.cross(normal, side)
    toward = math.cos(roll) * side + math.sin(roll) * up
    anchor = center + major * toward
    axis = np.cross(normal, toward)
    end = anchor + major * (-math.cos(arc) * toward + math.sin(arc) * normal)
    return PartialTorus(anchor, axis, center, end, radius)


class Local(NamedTuple):
    """The current corridor of each UAV, gathered from PackedRoutes: arrays (B, N, ...)."""

    kind: NDArray[np.int64]
    anchor: FloatArray
    rotation: FloatArray
    radius: FloatArray
    length: FloatArray
    major: FloatArray
    mu: FloatArray
    exit_center: FloatArray
    exit_normal: FloatArray


class Measure(NamedTuple):
    """Where points are relative to their corridors: (B, N) arrays, q is (B, N, 3)."""

    q: FloatArray
    wall: FloatArray
    inside: NDArray[np.bool_]
    progress: FloatArray


def measure(local: Local, p: FloatArray) -> Measure:
    """Standard-frame position, wall distance, containment and progress of points p."""
    q = np.matmul(local.rotation, (p - local.anchor)[..., None])[..., 0]
    is_torus = local.kind == TORUS
    safe_length = np.where(is_torus, 1.0, local.length)
    wall = np.where(is_torus, torus_wall_distance(q, local.radius, local.major),
                    cylinder_wall_distance(q, local.radius))
    angle = torus_angle(q)
    within = np.where(is_torus, (angle >= local.mu - 1e-12) & (angle <= 0.5 * np.pi + 1e-12),
                      np.abs(q[..., 2]) <= 0.5 * safe_length)
    progress = np.where(is_torus, torus_progress(q, local.mu), cylinder_progress(q, safe_length))
    return Measure(q, wall, (wall <= 0) & within, progress)


class PackedRoutes:
    """Routes of B worlds with K corridors each as (B, K, ...) arrays."""

    def __init__(self, num_worlds: int, num_corridors: int):
        b, k = num_worlds, num_corridors
        self.num_corridors = k
        self.kind = np.zeros((b, k), dtype=np.int64)
        self.anchor = np.zeros((b, k, 3))
        self.rotation = np.tile(np.eye(3), (b, k, 1, 1))
        self.radius = np.ones((b, k))
        self.length = np.ones((b, k))
        self.major = np.zeros((b, k))
        self.mu = np.zeros((b, k))
        self.entry_center = np.zeros((b, k, 3))
        self.entry_normal = np.zeros((b, k, 3))
        self.exit_center = np.zeros((b, k, 3))
        self.exit_normal = np.zeros((b, k, 3))
        self._rows = np.arange(b)[:, None]

    def set_world(self, b: int, route: Route) -> None:
        if len(route) != self.num_corridors:
            raise ValueError(f"route has {len(route)} corridors, the batch expects "
                             f"{self.num_corridors}")
        for k, c in enumerate(route.corridors):
            self.kind[b, k] = c.kind
            self.anchor[b, k] = c.anchor
            self.rotation[b, k] = c.rotation
            self.radius[b, k] = c.radius
            self.length[b, k] = c.length if c.kind == CYLINDER else 0.0
            self.major[b, k] = c.major if c.kind == TORUS else 0.0
            self.mu[b, k] = c.mu if c.kind == TORUS else 0.0
            self.entry_center[b, k] = c.entry_center
            self.entry_normal[b, k] = c.entry_normal
            self.exit_center[b, k] = c.exit_center
            self.exit_normal[b, k] = c.exit_normal

    def local(self, corridor_index: NDArray[np.int64]) -> Local:
        """Gather the corridor `corridor_index[b, i]` of world b for every UAV i."""
        rows, idx = self._rows, corridor_index
        return Local(self.kind[rows, idx], self.anchor[rows, idx], self.rotation[rows, idx],
                     self.radius[rows, idx], self.length[rows, idx], self.major[rows, idx],
                     self.mu[rows, idx], self.exit_center[rows, idx], self.exit_normal[rows, idx])

    def shape_features(self, corridor_index: NDArray[np.int64]) -> tuple[FloatArray, FloatArray]:
        """(kind, [r, l or R, mu]) of the given corridors; (B, N) and (B, N, 3)."""
        rows, idx = self._rows, corridor_index
        kind = self.kind[rows, idx]
        second = np.where(kind == TORUS, self.major[rows, idx], self.length[rows, idx])
        return kind, np.stack([self.radius[rows, idx], second, self.mu[rows, idx]], axis=-1)
