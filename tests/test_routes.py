"""Routes: shared discs, curriculum bounds, test mode, letters."""

import numpy as np
import pytest

from mjcorridor.config import CorridorSampling
from mjcorridor.geometry import TORUS
from mjcorridor.routes import PackedRoutes, Route, make_route


def test_discs_are_shared_exactly_on_1000_random_routes():
    rng = np.random.default_rng(0)
    for _ in range(1000):
        n = int(rng.integers(1, 7))
        route = make_route(n, rng=rng, difficulty=float(rng.uniform(0.05, 1.0)))
        assert len(route) == n
        for a, b in zip(route.corridors, route.corridors[1:], strict=False):
            np.testing.assert_allclose(a.exit_center, b.entry_center, atol=1e-9)
            np.testing.assert_allclose(a.exit_normal, b.entry_normal, atol=1e-9)
            # the flow direction at the join is continuous: just past the disc is inside b
            p = a.exit_center + 1e-3 * a.exit_normal
            assert b.contains(p) and not a.contains(p + 1e-3 * a.exit_normal)


@pytest.mark.parametrize("zeta", [0.1, 0.5, 1.0])
def test_curriculum_bounds(zeta):
    s = CorridorSampling()
    packed = PackedRoutes(2000, 1)
    rng = np.random.default_rng(1)
    packed.draw(np.arange(2000), "c", rng=rng, difficulty=zeta, test=False, sampling=s)
    lengths = packed.length[:, 0]
    assert lengths.min() >= s.l_min and lengths.max() <= s.l_min + s.dl * zeta
    assert lengths.max() > s.l_min + 0.95 * s.dl * zeta
    packed.draw(np.arange(2000), "t", rng=rng, difficulty=zeta, test=False, sampling=s)
    mu = packed.mu[:, 0]
    assert mu.min() >= np.pi / 2 * (0.9 - zeta) - 1e-12
    assert mu.max() <= np.pi / 2 * (1.0 - zeta) + 1e-12
    major = packed.major[:, 0]
    assert major.min() >= s.major_min and major.max() <= s.major_max


def test_test_mode_is_quarter_tori_and_longest_cylinders():
    s = CorridorSampling()
    route = make_route("cttc", rng=np.random.default_rng(2), test=True)
    assert route.spec == "cttc"
    for c in route.corridors:
        if c.kind == TORUS:
            assert c.mu == pytest.approx(0.0, abs=1e-12)
            assert c.arc == pytest.approx(np.pi / 2)
        else:
            assert c.length == s.l_min + s.dl


def test_random_spec_draws_both_types():
    rng = np.random.default_rng(3)
    specs = {make_route(4, rng=rng).spec for _ in range(50)}
    assert len(specs) > 5 and all(set(s) <= {"c", "t"} for s in specs)


@pytest.mark.parametrize("spec, message", [("cxt", "unknown corridor letter 'x'"),
                                           ("", "empty"), (0, ">= 1"), (2.5, "route must be")])
def test_bad_specs(spec, message):
    with pytest.raises(ValueError, match=message):
        make_route(spec, rng=np.random.default_rng(0))


def test_disconnected_route_names_corridor():
    a = make_route("cc", rng=np.random.default_rng(0))
    b = make_route("c", rng=np.random.default_rng(1))
    moved = type(b.corridors[0])(b.corridors[0].anchor + 1.0, b.corridors[0].direction, 2.0,
                                 b.corridors[0].length)
    with pytest.raises(ValueError, match="corridor_1"):
        Route((a.corridors[0], moved))


def test_local_gathers_each_worlds_own_corridor_and_refuses_an_index_past_it():
    packed = PackedRoutes(3, 4)
    rng = np.random.default_rng(4)
    packed.draw(np.arange(3), 4, rng=rng, difficulty=1.0, test=False, sampling=CorridorSampling())
    index = np.array([[0, 3], [2, 1], [3, 3]])
    local = packed.local(index)
    for w in range(3):
        for i in range(2):
            k = index[w, i]
            np.testing.assert_array_equal(local.anchor[w, i], packed.anchor[w, k])
            np.testing.assert_array_equal(local.rotation[w, i], packed.rotation[w, k])
            assert local.kind[w, i] == packed.kind[w, k]
    # index K would be the next world's first corridor in the flat gather: refused
    for bad in (np.array([[0, 4], [0, 0], [0, 0]]), np.array([[0, -1], [0, 0], [0, 0]])):
        with pytest.raises(IndexError, match=r"corridor index out of range \[0, 4\)"):
            packed.local(bad)
