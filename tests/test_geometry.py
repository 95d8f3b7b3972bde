"""Corridor shapes against slow obvious versions (docs/design.md section 3)."""

import math

import numpy as np
import pytest

from mjcorridor.geometry import Cylinder, PartialTorus
from mjcorridor.routes import PackedRoutes, make_route, measure


def random_unit(rng):
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def random_cylinder(rng):
    return Cylinder(rng.uniform(-5, 5, 3), random_unit(rng), rng.uniform(0.5, 3),
                    rng.uniform(2, 20))


def random_torus(rng):
    anchor, axis = rng.uniform(-5, 5, 3), random_unit(rng)
    e1 = np.cross(axis, random_unit(rng))
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    major, arc = rng.uniform(4, 10), rng.uniform(0.2, np.pi)
    begin = anchor + major * e1
    end = anchor + major * (math.cos(arc) * e1 + math.sin(arc) * e2)
    return PartialTorus(anchor, axis, begin, end, rng.uniform(0.5, 3.5))


def slow_wall_distance(c, p):
    """Distance to the nearest point of the centre line (axis or circle) minus r."""
    if isinstance(c, Cylinder):
        rel = p - c.anchor
        return np.linalg.norm(rel - (rel @ c.direction) * c.direction) - c.radius
    rel = p - c.anchor
    in_plane = rel - (rel @ c.axis) * c.axis
    nearest = c.anchor + c.major * in_plane / np.linalg.norm(in_plane)
    return np.linalg.norm(p - nearest) - c.radius


def slow_contains(c, p):
    if slow_wall_distance(c, p) > 0:
        return False
    if isinstance(c, Cylinder):
        return abs((p - c.anchor) @ c.direction) <= c.length / 2
    # inside the arc: on the flow side of the entry plane and behind the exit plane,
    # measured by the angle swept from the entry radius about the axis
    r0 = (c.entry_center - c.anchor) / c.major
    rel = p - c.anchor
    angle = math.atan2(np.cross(r0, rel) @ c.axis, r0 @ rel)
    if angle < -1e-12:
        angle += 2 * np.pi
    return angle <= c.arc + 1e-12 or angle >= 2 * np.pi - 1e-12


@pytest.mark.parametrize("make", [random_cylinder, random_torus])
def test_wall_distance_and_contains_match_slow_versions(make):
    rng = np.random.default_rng(0)
    for _ in range(30):
        c = make(rng)
        pts = c.centerline(rng.uniform(-0.2, 1.2, 40)) + rng.normal(scale=c.radius, size=(40, 3))
        fast_wall = c.wall_distance(pts)
        fast_in = c.contains(pts)
        for p, w, inside in zip(pts, fast_wall, fast_in, strict=True):
            assert w == pytest.approx(slow_wall_distance(c, p), abs=1e-9)
            assert inside == slow_contains(c, p)
        # inside implies negative wall distance; both outcomes occur
        assert np.all(fast_wall[fast_in] <= 0)
    assert fast_in.any() and (~fast_in).any()


@pytest.mark.parametrize("make", [random_cylinder, random_torus])
def test_centerline_is_minus_r_and_progress_monotonic(make):
    rng = np.random.default_rng(1)
    for _ in range(20):
        c = make(rng)
        s = np.linspace(0, 1, 50)
        line = c.centerline(s)
        np.testing.assert_allclose(c.wall_distance(line), -c.radius, atol=1e-9)
        np.testing.assert_allclose(c.progress(line), s, atol=1e-9)
        assert np.all(np.diff(c.progress(line)) > 0)
        assert np.all(c.contains(line[1:-1]))


def test_cylinder_standard_frame():
    rng = np.random.default_rng(2)
    for _ in range(20):
        c = random_cylinder(rng)
        np.testing.assert_allclose(c.to_standard(c.exit_center), [0, 0, c.length / 2], atol=1e-9)
        np.testing.assert_allclose(c.to_standard(c.entry_center), [0, 0, -c.length / 2],
                                   atol=1e-9)
        np.testing.assert_allclose(c.to_standard_vectors(c.exit_normal), [0, 0, 1], atol=1e-12)
        np.testing.assert_allclose(c.shape_params(), [c.radius, c.length])


def test_torus_standard_frame():
    rng = np.random.default_rng(3)
    for _ in range(20):
        t = random_torus(rng)
        np.testing.assert_allclose(t.to_standard(t.exit_center), [0, t.major, 0], atol=1e-9)
        np.testing.assert_allclose(t.to_standard(t.entry_center),
                                   [t.major * math.cos(t.mu), t.major * math.sin(t.mu), 0],
                                   atol=1e-9)
        # flow counter-clockwise about +z: at the exit the flow is -x
        np.testing.assert_allclose(t.to_standard_vectors(t.exit_normal), [-1, 0, 0], atol=1e-12)
        np.testing.assert_allclose(t.to_standard_vectors(t.axis), [0, 0, 1], atol=1e-12)
        assert t.arc == pytest.approx(np.pi / 2 - t.mu)
        np.testing.assert_allclose(t.shape_params(), [t.radius, t.major, t.mu])


@pytest.mark.parametrize("make", [random_cylinder, random_torus])
def test_transforms_are_isometries_and_round_trip(make):
    rng = np.random.default_rng(4)
    c = make(rng)
    p = rng.normal(size=(100, 3)) * 10
    q = c.to_standard(p)
    np.testing.assert_allclose(c.from_standard(q), p, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(q[1:] - q[:-1], axis=-1),
                               np.linalg.norm(p[1:] - p[:-1], axis=-1), atol=1e-9)
    v = rng.normal(size=(100, 3))
    np.testing.assert_allclose(c.from_standard_vectors(c.to_standard_vectors(v)), v, atol=1e-12)
    np.testing.assert_allclose(c.rotation @ c.rotation.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(c.rotation) == pytest.approx(1.0)


def test_crosses_exit_cases():
    c = Cylinder([0, 0, 0], [1, 0, 0], 2.0, 10.0)
    assert c.crosses_exit([4.5, 0, 0], [5.5, 0.5, 0])
    assert not c.crosses_exit([5.5, 0, 0], [4.5, 0, 0])           # backwards
    assert not c.crosses_exit([3.0, 0, 0], [4.9, 0, 0])           # short of the plane
    assert not c.crosses_exit([4.5, 2.5, 0], [5.5, 2.5, 0])       # plane crossed outside the disc
    assert not c.crosses_exit([-5.5, 0, 0], [-4.5, 0, 0])         # the entry plane is not the exit
    both = c.crosses_exit(np.array([[4.5, 0, 0], [4.5, 2.5, 0]]),
                          np.array([[5.5, 0, 0], [5.5, 2.5, 0]]))
    assert both.tolist() == [True, False]
    t = PartialTorus([0, 0, 0], [0, 0, 1], [5, 0, 0], [0, 5, 0], 1.0)
    assert t.crosses_exit([0.2, 5, 0], [-0.2, 5.1, 0])
    assert not t.crosses_exit([0.2, 6.5, 0], [-0.2, 6.5, 0])
    assert not t.crosses_exit([0.2, -5, 0], [-0.2, -5, 0])       # same plane, far side


def test_packed_kernels_match_objects_on_random_points():
    rng = np.random.default_rng(5)
    routes = [make_route(6, rng=rng, difficulty=rng.uniform(0.1, 1)) for _ in range(20)]
    packed = PackedRoutes(len(routes), 6)
    for b, r in enumerate(routes):
        packed.set_route(np.array([b]), r)
    index = rng.integers(0, 6, size=(20, 30))
    centres = np.array([[routes[b].corridors[k].centerline(rng.uniform(-0.1, 1.1))
                         for k in index[b]] for b in range(20)])
    p = centres + rng.normal(scale=1.5, size=centres.shape)
    m = measure(packed.local(index), p)
    for b in range(20):
        for i in range(30):
            c = routes[b].corridors[index[b, i]]
            assert m.wall[b, i] == pytest.approx(c.wall_distance(p[b, i]), abs=1e-9)
            assert m.inside[b, i] == c.contains(p[b, i])
            assert m.progress[b, i] == pytest.approx(c.progress(p[b, i]), abs=1e-9)
            np.testing.assert_allclose(m.q[b, i], c.to_standard(p[b, i]), atol=1e-9)


@pytest.mark.parametrize("args, field", [
    (([0, 0, 0], [1, 0, 0], 0.0, 5.0), "radius"),
    (([0, 0, 0], [1, 0, 0], 2.0, -1.0), "length"),
    (([0, 0, 0], [0, 0, 0], 2.0, 5.0), "direction"),
    (([0, np.nan, 0], [1, 0, 0], 2.0, 5.0), "anchor"),
])
def test_invalid_cylinder_names_the_parameter(args, field):
    with pytest.raises(ValueError, match=field):
        Cylinder(*args)


@pytest.mark.parametrize("args, field", [
    (([0, 0, 0], [0, 0, 1], [5, 0, 0], [0, 6, 0], 1.0), "same distance"),
    (([0, 0, 0], [0, 0, 1], [5, 0, 0], [0, 5, 0], -1.0), "radius"),
    (([0, 0, 0], [0, 0, 0], [5, 0, 0], [0, 5, 0], 1.0), "axis"),
    (([0, 0, 0], [0, 0, 1], [5, 0, 0], [0, -5, 0], 1.0), "arc"),
    (([0, 0, 0], [0, 0, 1], [5, 0, 0], [0, 5, 0], 6.0), "major radius"),
])
def test_invalid_torus_names_the_parameter(args, field):
    with pytest.raises(ValueError, match=field):
        PartialTorus(*args)
