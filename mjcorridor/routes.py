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
    KIND_LETTERS,
    TORUS,
    Corridor,
    Cylinder,
    FloatArray,
    PartialTorus,
    axial_distance,
    circle_distance,
    cylinder_progress,
    torus_angle,
    torus_progress,
)

DISC_TOLERANCE = 1e-6
MAX_CORRIDORS = 1000
"""The most corridors a route spec may give (letters or a count); the paper's and HTransRL's
longest routes have 10. A longer spec is refused in one line before anything is drawn: a
route's draws and packed arrays grow with its corridors in every world, so a count such as
10**9 would otherwise fill the machine's memory."""


@dataclass(frozen=True)
class Route:
    """A one-way chain of corridors; corridor k's exit disc is corridor k+1's entry disc."""

    corridors: tuple[Corridor, ...]

    def __post_init__(self) -> None:
        if not self.corridors:
            raise ValueError("a route needs at least one corridor")
        for k, (a, b) in enumerate(zip(self.corridors, self.corridors[1:], strict=False)):
            gap = math.dist(a.exit_center, b.entry_center)
            turn = math.dist(a.exit_normal, b.entry_normal)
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
        if len(spec) > MAX_CORRIDORS:
            raise ValueError(f"route has {len(spec)} letters, more than the {MAX_CORRIDORS} "
                             "corridors a route may have")
        bad = sorted(set(spec) - set(KIND_LETTERS))
        if bad:
            raise ValueError(f"unknown corridor letter {bad[0]!r} in route {spec!r} "
                             "(use 'c' for a cylinder, 't' for a torus)")
        return spec
    if spec < 1:
        raise ValueError(f"route corridor count must be >= 1, got {spec}")
    if spec > MAX_CORRIDORS:
        raise ValueError(f"route corridor count must be <= {MAX_CORRIDORS}, got {spec}")
    return "".join(rng.choice(["c", "t"], size=int(spec)))


def check_generator(rng, caller: str) -> None:
    """TypeError (one line) unless `rng` is a numpy Generator (np.random.default_rng(seed))."""
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"{caller} needs rng=np.random.default_rng(seed), got "
                        f"{type(rng).__name__}")


def check_seed(seed, caller: str) -> None:
    """One line for a seed numpy would refuse with its own words ("expected non-negative
    integer", "SeedSequence expects int or sequence of ints"): ValueError for a negative
    integer, TypeError for a bool, a float, a string or any other object. None, integers
    >= 0, sequences of them and numpy's seed types pass."""
    seed_types = (np.random.SeedSequence, np.random.BitGenerator, np.random.Generator)
    if seed is None or isinstance(seed, seed_types):
        return
    values = np.asarray(seed, dtype=object).ravel() if isinstance(
        seed, list | tuple | np.ndarray) else [seed]
    if not len(values) or not all(isinstance(v, int | np.integer) and not isinstance(
            v, bool | np.bool_) for v in values):
        shown = " ".join(repr(seed).split())[:80]
        raise TypeError(f"{caller}: seed must be a non-negative integer or None, got {shown}")
    if any(v < 0 for v in values):
        raise ValueError(f"{caller}: seed must be a non-negative integer or None, got {seed}")


def saved_array(saved: dict, key: str, label: str, shape: tuple, integer: bool
                ) -> np.ndarray:
    """A copy of saved[key] (a saved state's array) as numpy made it, checked to be there,
    of `shape` and of integers (or real numbers); ValueError (one line, starting with
    `label`) otherwise. The caller casts it and checks its values."""
    try:
        value = np.array(saved[key]) if key in saved else None
    except (TypeError, ValueError):
        raise ValueError(f"{label} is not an array") from None
    if value is None or value.shape != shape:
        raise ValueError(f"{label} has shape {None if value is None else value.shape}, "
                         f"expected {shape}")
    if value.dtype.kind not in ("iu" if integer else "fiu"):
        raise ValueError(f"{label} must hold {'integers' if integer else 'real numbers'}, got "
                         f"dtype {value.dtype}")
    return value


def make_route(spec: str | int, *, rng: np.random.Generator, difficulty: float = 1.0,
               test: bool = False, sampling: CorridorSampling | None = None) -> Route:
    """Draw one route (see `draw_routes` for the sampling)."""
    check_generator(rng, "make_route")
    packed = PackedRoutes(1, len(parse_spec(spec, np.random.default_rng(0))))
    packed.draw(np.array([0]), spec, rng=rng, difficulty=difficulty, test=test,
                sampling=sampling or CorridorSampling())
    return packed.route(0)


def _rows_cross(a: FloatArray, b: FloatArray) -> FloatArray:
    return np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], axis=-1)


def _rows_unit(a: FloatArray) -> FloatArray:
    return a / np.sqrt(np.sum(a * a, axis=-1, keepdims=True))


def frames_from_axes(z_axis: FloatArray) -> FloatArray:
    """Row-wise `geometry.frame_from_axis`: (W, 3) unit axes -> (W, 3, 3) rotations."""
    helper = np.where((np.abs(z_axis[:, 2]) < 0.9)[:, None], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0])
    e_x = _rows_unit(_rows_cross(helper, z_axis))
    return np.stack([e_x, _rows_cross(z_axis, e_x), z_axis], axis=1)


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
    q = np.einsum("...ij,...j->...i", local.rotation, p - local.anchor)
    is_torus = local.kind == TORUS
    safe_length = np.where(is_torus, 1.0, local.length)
    # geometry's wall distances, sharing the axial distance (and the angle, below)
    axial, angle = axial_distance(q), torus_angle(q)
    wall = np.where(is_torus, circle_distance(q, local.major, axial), axial) - local.radius
    within = np.where(is_torus, (angle >= local.mu - 1e-12) & (angle <= 0.5 * np.pi + 1e-12),
                      np.abs(q[..., 2]) <= 0.5 * safe_length)
    progress = np.where(is_torus, torus_progress(q, local.mu, angle),
                        cylinder_progress(q, safe_length))
    return Measure(q, wall, (wall <= 0) & within, progress)


class PackedRoutes:
    """Routes of B worlds with K corridors each as (B, K, ...) arrays.

    The arrays are what the simulator reads; ``route(b)`` rebuilds the readable objects.
    """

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
        self.entry_frame = np.tile(np.eye(3), (b, 1, 1))
        self._rows = np.arange(b)[:, None]

    FIELDS = ("kind", "anchor", "rotation", "radius", "length", "major", "mu", "entry_center",
              "entry_normal", "exit_center", "exit_normal", "entry_frame")
    """entry_frame: (B, 3, 3) frames_from_axes of the route's entry normal (spawning)."""

    def arrays(self) -> dict[str, np.ndarray]:
        """The packed arrays by name (the state to save; inverse: ``from_arrays``)."""
        return {name: getattr(self, name) for name in self.FIELDS}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> PackedRoutes:
        """PackedRoutes holding copies of `arrays` (as returned by ``arrays``); ValueError
        naming a missing or misshapen array."""
        kind = np.asarray(arrays.get("kind"))
        if kind.ndim != 2:
            raise ValueError("packed routes need a (B, K) 'kind' array")
        packed = cls(*kind.shape)
        for name in cls.FIELDS:
            if name not in arrays:
                raise ValueError(f"packed routes miss the array {name!r}")
            value, into = np.asarray(arrays[name]), getattr(packed, name)
            if value.shape != into.shape:
                raise ValueError(f"packed routes array {name!r} has shape {value.shape}, "
                                 f"expected {into.shape}")
            into[...] = value
        return packed

    def copy_rows(self, src: PackedRoutes, src_rows: NDArray[np.int64],
                  worlds: NDArray[np.int64]) -> None:
        """Give world worlds[i] the route of src's world src_rows[i]."""
        for name in self.FIELDS:
            getattr(self, name)[worlds] = getattr(src, name)[src_rows]

    def set_route(self, worlds: NDArray[np.int64], route: Route) -> None:
        """Give every world in `worlds` the same route."""
        if len(route) != self.num_corridors:
            raise ValueError(f"route has {len(route)} corridors, the batch expects "
                             f"{self.num_corridors}")
        self.entry_frame[worlds] = frames_from_axes(np.asarray(route.corridors[0].entry_normal,
                                                               dtype=float)[None])
        for k, c in enumerate(route.corridors):
            self.set_corridor(worlds, k, c)

    def set_corridor(self, worlds: NDArray[np.int64], k: int, c: Corridor) -> None:
        """Write corridor object `c` as corridor k of every world in `worlds` (the entry
        frame is the caller's: it belongs to the route, not to one corridor)."""
        torus = c.kind == TORUS
        self.kind[worlds, k] = c.kind
        self.anchor[worlds, k] = c.anchor
        self.rotation[worlds, k] = c.rotation
        self.radius[worlds, k] = c.radius
        self.length[worlds, k] = 0.0 if torus else c.length
        self.major[worlds, k] = c.major if torus else 0.0
        self.mu[worlds, k] = c.mu if torus else 0.0
        self.entry_center[worlds, k] = c.entry_center
        self.entry_normal[worlds, k] = c.entry_normal
        self.exit_center[worlds, k] = c.exit_center
        self.exit_normal[worlds, k] = c.exit_normal

    def draw(self, worlds: NDArray[np.int64], spec: str | int, *, rng: np.random.Generator,
             difficulty: float, test: bool, sampling: CorridorSampling) -> None:
        """Draw a new route for each world in `worlds`, all at once (paper III).

        spec: letters, or a corridor count (types drawn per world). difficulty: zeta in
        (0, 1]: cylinder length U(l_min, l_min + dl*zeta), torus entry angle
        mu = pi/2 * U(0.9 - zeta, 1 - zeta). test: quarter tori and l = l_min + dl.
        Each torus bends towards a uniformly random direction about the incoming flow.
        """
        if not (0.0 < difficulty <= 1.0):
            raise ValueError(f"difficulty must be in (0, 1], got {difficulty!r}")
        w, k, s = len(worlds), self.num_corridors, sampling
        if isinstance(spec, str):
            kinds = np.tile([KIND_LETTERS[c] for c in parse_spec(spec, rng)], (w, 1))
        else:
            kinds = rng.integers(0, 2, size=(w, k))
        length = (np.full((w, k), s.l_min + s.dl) if test
                  else rng.uniform(s.l_min, s.l_min + s.dl * difficulty, (w, k)))
        major = rng.uniform(s.major_min, s.major_max, (w, k))
        mu = (np.zeros((w, k)) if test
              else 0.5 * np.pi * rng.uniform(0.9 - difficulty, 1.0 - difficulty, (w, k)))
        roll = rng.uniform(0.0, 2.0 * np.pi, (w, k))
        center = np.tile([0.0, 0.0, s.altitude], (w, 1))
        normal = np.tile([1.0, 0.0, 0.0], (w, 1))
        for j in range(k):
            torus = kinds[:, j] == TORUS
            frame = frames_from_axes(normal)
            if j == 0:
                self.entry_frame[worlds] = frame
            tor = _torus_rows(frame, center, major[:, j], mu[:, j], roll[:, j])
            cyl_exit = center + length[:, j, None] * normal
            pick = torus[:, None]
            self.kind[worlds, j] = kinds[:, j]
            self.anchor[worlds, j] = np.where(pick, tor["anchor"], 0.5 * (center + cyl_exit))
            self.rotation[worlds, j] = np.where(pick[..., None], tor["rotation"], frame)
            self.radius[worlds, j] = s.radius
            self.length[worlds, j] = np.where(torus, 0.0, length[:, j])
            self.major[worlds, j] = np.where(torus, major[:, j], 0.0)
            self.mu[worlds, j] = np.where(torus, mu[:, j], 0.0)
            self.entry_center[worlds, j] = center
            self.entry_normal[worlds, j] = normal
            center = np.where(pick, tor["exit_center"], cyl_exit)
            normal = np.where(pick, tor["exit_normal"], normal)
            self.exit_center[worlds, j] = center
            self.exit_normal[worlds, j] = normal

    def corridor(self, b: int, k: int) -> Corridor:
        """Corridor k of world b as an object."""
        if self.kind[b, k] == TORUS:
            return PartialTorus(self.anchor[b, k], self.rotation[b, k, 2],
                                self.entry_center[b, k], self.exit_center[b, k],
                                self.radius[b, k])
        return Cylinder(self.anchor[b, k], self.rotation[b, k, 2], self.radius[b, k],
                        self.length[b, k])

    def route(self, b: int) -> Route:
        """The corridor objects of world b."""
        return Route(tuple(self.corridor(b, k) for k in range(self.num_corridors)))

    def _select(self, worlds: NDArray[np.int64] | None) -> NDArray[np.int64]:
        return self._rows if worlds is None else np.asarray(worlds)[:, None]

    def local(self, corridor_index: NDArray[np.int64],
              worlds: NDArray[np.int64] | None = None) -> Local:
        """Gather corridor `corridor_index[w, i]` of each world w (all, or `worlds`); an
        index outside [0, K) raises IndexError (the flat gather would read another world)."""
        if corridor_index.size and not (0 <= corridor_index.min()
                                        and corridor_index.max() < self.num_corridors):
            raise IndexError(f"corridor index out of range [0, {self.num_corridors}): "
                             f"{corridor_index.min()}..{corridor_index.max()}")
        flat = self._select(worlds) * self.num_corridors + corridor_index    # rows of B K
        return Local(*(_corridor_rows(getattr(self, name)).take(flat, axis=0)
                       for name in Local._fields))

    def local_at(self, worlds: NDArray[np.int64], corridor_index: NDArray[np.int64]) -> Local:
        """Gather corridor corridor_index[m] of world worlds[m] for M single UAVs: (M, ...)."""
        return Local(*(a[:, 0] for a in self.local(corridor_index[:, None], worlds)))

    def shape_table(self, worlds: NDArray[np.int64] | None = None) -> FloatArray:
        """(B, K+1, 6) for all worlds, or (W, K+1, 6) for `worlds`: [is cylinder, is torus,
        r, l, R, mu] of every corridor (l is 0 for a torus, R and mu 0 for a cylinder); row K
        is zeros, the 'next corridor' of the last."""
        sel = slice(None) if worlds is None else worlds
        kind = self.kind[sel]
        torus = kind == TORUS
        table = np.zeros((kind.shape[0], self.num_corridors + 1, 6))
        table[:, :-1] = np.stack([~torus, torus, self.radius[sel], self.length[sel],
                                  self.major[sel], self.mu[sel]], axis=-1)
        return table


def _corridor_rows(table: np.ndarray) -> np.ndarray:
    """A (B, K, ...) packed array as (B K, ...) rows, corridor k of world b at row b K + k."""
    return table.reshape((-1,) + table.shape[2:])


def _torus_rows(frame: FloatArray, center: FloatArray, major: FloatArray, mu: FloatArray,
                roll: FloatArray) -> dict[str, FloatArray]:
    """Tori entered at discs (center, frame[:, 2]) with `frame` = frames_from_axes(normal),
    turning by pi/2 - mu towards the direction at angle `roll` about the normal.

    With (side, up, normal) right-handed, toward = cos(roll) side + sin(roll) up and the
    torus axis normal x toward = cos(roll) up - sin(roll) side; the exit radial direction
    is -cos(arc) toward + sin(arc) normal, and radial x axis = -cos(arc) normal -
    sin(arc) toward, so no cross product is needed.
    """
    side, up, normal = frame[:, 0], frame[:, 1], frame[:, 2]
    c, s = np.cos(roll)[:, None], np.sin(roll)[:, None]
    toward = c * side + s * up
    axis = c * up - s * side
    arc = (0.5 * np.pi - mu)[:, None]
    ca, sa = np.cos(arc), np.sin(arc)
    radial = sa * normal - ca * toward
    anchor = center + major[:, None] * toward
    return {"anchor": anchor,
            "rotation": np.stack([-ca * normal - sa * toward, radial, axis], axis=1),
            "exit_center": anchor + major[:, None] * radial,
            "exit_normal": ca * normal + sa * toward}
