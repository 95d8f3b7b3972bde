"""Corridor shapes of the paper (section II): truncated cylinders and partial tori.

Pure numpy. Every method broadcasts over leading axes of its point arguments (``(..., 3)``).
The measuring kernels work in a corridor's *standard frame* and take the shape parameters
as arrays, so the same code serves one ``Cylinder`` object and the packed route arrays of
many worlds (``routes.PackedRoutes``).

Standard frames (docs/design.md section 3):
- cylinder: anchor (centre) at the origin, direction along +z, entry disc at z = -l/2,
  exit disc at z = +l/2;
- torus: anchor at the origin, axis along +z, exit centre at (0, R, 0), flow
  counter-clockwise, the arc spans the angles [mu, pi/2] of the x-y plane.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

CYLINDER, TORUS = 0, 1
KIND_LETTERS = {"c": CYLINDER, "t": TORUS}

FloatArray = NDArray[np.float64]


def _vector(value: ArrayLike, name: str) -> FloatArray:
    arr = np.array(value, dtype=np.float64)
    if arr.shape != (3,) or not math.isfinite(arr @ arr):
        raise ValueError(f"{name} must be 3 finite numbers, got {value!r}")
    return arr


def _unit(value: ArrayLike, name: str) -> FloatArray:
    arr = _vector(value, name)
    norm = math.sqrt(arr @ arr)
    if norm < 1e-12:
        raise ValueError(f"{name} must be a non-zero vector")
    return arr / norm


def _positive(value: float, name: str) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be positive, got {value!r}")
    return value


def cross(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Cross product of two 3-vectors (np.cross costs ~40 us per call; this ~2 us)."""
    (a0, a1, a2), (b0, b1, b2) = a, b
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def dot(a: FloatArray, b: FloatArray) -> FloatArray:
    """Dot products over the last axis (of length 3), broadcasting the leading axes; about
    twice as fast as np.einsum on (..., 3) arrays."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def frame_from_axis(z_axis: FloatArray) -> FloatArray:
    """A right-handed rotation whose rows are (e_x, e_y, e_z) with e_z = z_axis (unit)."""
    helper = (0.0, 0.0, 1.0) if abs(z_axis[2]) < 0.9 else (1.0, 0.0, 0.0)
    e_x = cross(helper, z_axis)
    e_x /= math.sqrt(e_x @ e_x)
    return np.stack([e_x, cross(z_axis, e_x), z_axis])


# ---------------------------------------------------------------- standard-frame kernels


def axial_distance(q: FloatArray) -> FloatArray:
    """Distance from the standard frame's z axis (what both wall distances start from)."""
    return np.hypot(q[..., 0], q[..., 1])


def circle_distance(q: FloatArray, major: ArrayLike,
                    axial: FloatArray | None = None) -> FloatArray:
    """Distance to a torus's centre circle (radius R in the x-y plane); axial: q's
    axial_distance, if already taken."""
    return np.hypot((axial_distance(q) if axial is None else axial) - major, q[..., 2])


def cylinder_wall_distance(q: FloatArray, radius: ArrayLike) -> FloatArray:
    """Radial distance to the axis minus r (negative inside). q in the standard frame."""
    return axial_distance(q) - radius


def cylinder_progress(q: FloatArray, length: ArrayLike) -> FloatArray:
    """Fraction of the length travelled: 0 on the entry disc, 1 on the exit disc."""
    return q[..., 2] / length + 0.5


def torus_wall_distance(q: FloatArray, radius: ArrayLike, major: ArrayLike) -> FloatArray:
    """Distance to the centre circle (radius R in the x-y plane) minus r."""
    return circle_distance(q, major) - radius


def torus_angle(q: FloatArray) -> FloatArray:
    """Angle of the point about the axis, from +x towards +y, in (-pi, pi]."""
    return np.arctan2(q[..., 1], q[..., 0])


def torus_progress(q: FloatArray, mu: ArrayLike, angle: FloatArray | None = None) -> FloatArray:
    """Fraction of the arc swept: 0 at the entry angle mu, 1 at pi/2 (angle: torus_angle(q),
    if already taken)."""
    return ((torus_angle(q) if angle is None else angle) - mu) / (0.5 * np.pi - mu)


def segment_crosses_disc(p0: FloatArray, p1: FloatArray, center: FloatArray,
                         normal: FloatArray, radius: ArrayLike) -> NDArray[np.bool_]:
    """True where p0 -> p1 passes the disc's plane along `normal` inside the disc.

    The segment must start strictly behind the plane and end on or past it.
    """
    s0 = np.sum((p0 - center) * normal, axis=-1)
    s1 = np.sum((p1 - center) * normal, axis=-1)
    through = (s0 < 0.0) & (s1 >= 0.0)
    t = np.where(through, s0 / np.where(through, s0 - s1, 1.0), 0.0)
    hit = p0 + t[..., None] * (p1 - p0)
    return through & (np.linalg.norm(hit - center, axis=-1) <= radius)


# ---------------------------------------------------------------- corridor objects


class _Corridor:
    """Shared frame handling. ``rotation`` rows are the standard axes in world coordinates."""

    kind: int
    letter: str
    anchor: FloatArray
    rotation: FloatArray
    radius: float
    entry_center: FloatArray
    entry_normal: FloatArray
    exit_center: FloatArray
    exit_normal: FloatArray

    def to_standard(self, p: ArrayLike) -> FloatArray:
        return (np.asarray(p, dtype=np.float64) - self.anchor) @ self.rotation.T

    def to_standard_vectors(self, v: ArrayLike) -> FloatArray:
        return np.asarray(v, dtype=np.float64) @ self.rotation.T

    def from_standard(self, q: ArrayLike) -> FloatArray:
        return np.asarray(q, dtype=np.float64) @ self.rotation + self.anchor

    def from_standard_vectors(self, w: ArrayLike) -> FloatArray:
        return np.asarray(w, dtype=np.float64) @ self.rotation

    def crosses_exit(self, p0: ArrayLike, p1: ArrayLike) -> NDArray[np.bool_]:
        """The segment p0 -> p1 crosses the exit plane (along the flow) inside the exit disc."""
        return segment_crosses_disc(np.asarray(p0, dtype=np.float64),
                                    np.asarray(p1, dtype=np.float64),
                                    self.exit_center, self.exit_normal, self.radius)


class Cylinder(_Corridor):
    """A horizontal lane: truncated cylinder with centre `anchor`, axis `direction` (flow)."""

    kind = CYLINDER
    letter = "c"

    def __init__(self, anchor: ArrayLike, direction: ArrayLike, radius: float, length: float):
        self.anchor = _vector(anchor, "Cylinder anchor")
        self.direction = _unit(direction, "Cylinder direction")
        self.radius = _positive(radius, "Cylinder radius")
        self.length = _positive(length, "Cylinder length")
        self.rotation = frame_from_axis(self.direction)
        half = 0.5 * self.length * self.direction
        self.entry_center = self.anchor - half
        self.exit_center = self.anchor + half
        self.entry_normal = self.direction.copy()
        self.exit_normal = self.direction.copy()

    @property
    def centerline_length(self) -> float:
        return self.length

    def wall_distance(self, p: ArrayLike) -> FloatArray:
        return cylinder_wall_distance(self.to_standard(p), self.radius)

    def contains(self, p: ArrayLike) -> NDArray[np.bool_]:
        q = self.to_standard(p)
        return (cylinder_wall_distance(q, self.radius) <= 0) & (
            np.abs(q[..., 2]) <= 0.5 * self.length)

    def progress(self, p: ArrayLike) -> FloatArray:
        return cylinder_progress(self.to_standard(p), self.length)

    def centerline(self, s: ArrayLike) -> FloatArray:
        """World points on the axis at progress fractions s (shape (...,) -> (..., 3))."""
        s = np.asarray(s, dtype=np.float64)[..., None]
        return self.entry_center + s * self.length * self.direction

    def shape_params(self) -> FloatArray:
        return np.array([self.radius, self.length])

    def __repr__(self) -> str:
        return (f"Cylinder(anchor={self.anchor.tolist()}, direction={self.direction.tolist()}, "
                f"radius={self.radius}, length={self.length})")


class PartialTorus(_Corridor):
    """A ramp: the tube of radius `radius` around an arc of the circle of centre `anchor`.

    `axis` is the circle's normal; the flow turns about it by the right-hand rule, from the
    entry disc centred at `begin` to the exit disc centred at `end`.
    """

    kind = TORUS
    letter = "t"

    def __init__(self, anchor: ArrayLike, axis: ArrayLike, begin: ArrayLike, end: ArrayLike,
                 radius: float):
        self.anchor = _vector(anchor, "PartialTorus anchor")
        self.axis = _unit(axis, "PartialTorus axis")
        begin = _vector(begin, "PartialTorus begin")
        end = _vector(end, "PartialTorus end")
        self.radius = _positive(radius, "PartialTorus radius")
        to_begin, to_end = begin - self.anchor, end - self.anchor
        self.major = math.sqrt(to_end @ to_end)
        if abs(math.sqrt(to_begin @ to_begin) - self.major) > 1e-6 * max(1.0, self.major):
            raise ValueError("PartialTorus begin and end must be at the same distance (R) "
                             "from the anchor")
        if self.major <= self.radius:
            raise ValueError(f"PartialTorus major radius R={self.major:g} must exceed "
                             f"radius r={self.radius:g}")
        tol = 1e-6 * self.major
        if abs(to_begin @ self.axis) > tol or abs(to_end @ self.axis) > tol:
            raise ValueError("PartialTorus begin and end must lie in the plane through the "
                             "anchor normal to the axis")
        e_y = to_end / self.major
        self.rotation = np.stack([cross(e_y, self.axis), e_y, self.axis])
        qb = self.rotation @ to_begin
        self.mu = float(np.arctan2(qb[1], qb[0]))
        self.arc = 0.5 * np.pi - self.mu
        if not (1e-9 < self.arc <= np.pi + 1e-9):
            raise ValueError(f"PartialTorus arc must be in (0, pi], got {self.arc:g} rad")
        self.entry_center, self.exit_center = begin, end
        self.entry_normal = cross(self.axis, to_begin / self.major)
        self.exit_normal = cross(self.axis, e_y)

    @property
    def centerline_length(self) -> float:
        return self.major * self.arc

    def wall_distance(self, p: ArrayLike) -> FloatArray:
        return torus_wall_distance(self.to_standard(p), self.radius, self.major)

    def contains(self, p: ArrayLike) -> NDArray[np.bool_]:
        q = self.to_standard(p)
        angle = torus_angle(q)
        return (torus_wall_distance(q, self.radius, self.major) <= 0) & (
            angle >= self.mu - 1e-12) & (angle <= 0.5 * np.pi + 1e-12)

    def progress(self, p: ArrayLike) -> FloatArray:
        return torus_progress(self.to_standard(p), self.mu)

    def centerline(self, s: ArrayLike) -> FloatArray:
        angle = self.mu + np.asarray(s, dtype=np.float64) * self.arc
        q = np.stack([self.major * np.cos(angle), self.major * np.sin(angle),
                      np.zeros_like(angle)], axis=-1)
        return self.from_standard(q)

    def shape_params(self) -> FloatArray:
        return np.array([self.radius, self.major, self.mu])

    def __repr__(self) -> str:
        return (f"PartialTorus(anchor={self.anchor.tolist()}, axis={self.axis.tolist()}, "
                f"begin={self.entry_center.tolist()}, end={self.exit_center.tolist()}, "
                f"radius={self.radius})")


Corridor = Cylinder | PartialTorus
