"""Corridor networks: shared junction discs, connected paths, layouts, the random generator,
the packed arrays (a chain packs as its route does) and path assignment."""

import math

import numpy as np
import pytest

from mjcorridor.config import CorridorSampling
from mjcorridor.geometry import TORUS, Cylinder, PartialTorus
from mjcorridor.networks import (
    LAYOUTS,
    Network,
    PackedNetworks,
    assign_paths,
    make_network,
    network,
)
from mjcorridor.routes import PackedRoutes, frames_from_axes, make_route, measure

R = CorridorSampling().radius


def random_networks(count, seed):
    """(network, corridors, merges, splits) drawn over counts, difficulties and test mode."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        merges, splits = (int(x) for x in rng.integers(0, 3, size=2))
        k = 2 * (merges + splits) + 1 + int(rng.integers(0, 5))
        net = make_network(k, merges, splits, rng=rng, test=bool(rng.random() < 0.3),
                           difficulty=float(rng.uniform(0.05, 1.0)))
        yield net, k, merges, splits


def ends(net, k):
    c = net.corridors[k]
    return (net.entry_disc[k], c.entry_center, c.entry_normal), \
        (net.exit_disc[k], c.exit_center, c.exit_normal)


def test_junction_discs_are_shared_exactly_on_1000_random_networks():
    junctions = 0
    for net, k, merges, splits in random_networks(1000, 0):
        assert len(net.corridors) == k
        assert len(net.merge_discs) == merges and len(net.split_discs) == splits
        assert len(net.origins) == 1 + merges and len(net.destinations) == 1 + splits
        assert len(net.paths) <= (1 + merges) * (1 + splits)
        for d in net.merge_discs + net.split_discs:
            junctions += 1
            into = [j for j in range(k) if net.exit_disc[j] == d]
            out = [j for j in range(k) if net.entry_disc[j] == d]
            assert into and out and len(into) + len(out) >= 3
            for j in into + out:
                (a, ca, na), (b, cb, nb) = ends(net, j)
                center, normal = (cb, nb) if b == d else (ca, na)
                np.testing.assert_allclose(center, net.disc_center[d], atol=1e-9)
                np.testing.assert_allclose(normal, net.disc_normal[d], atol=1e-9)
                assert net.corridors[j].radius == pytest.approx(net.disc_radius[d], abs=1e-9)
            # the flow is continuous through the disc for every corridor pair
            p = net.disc_center[d] + 1e-3 * net.disc_normal[d]
            q = net.disc_center[d] - 1e-3 * net.disc_normal[d]
            assert all(net.corridors[j].contains(p) for j in out)
            assert all(net.corridors[j].contains(q) for j in into)
            assert not any(net.corridors[j].contains(p + 1e-3 * net.disc_normal[d])
                           for j in into)
    assert junctions > 1000


def count_paths(net):
    """Paths per (origin, destination) by dynamic programming over the discs, no walk."""
    order, pending = [], {d: net.exit_disc.count(d) for d in range(net.num_discs)}
    ready = [d for d, n in pending.items() if n == 0]
    while ready:
        d = ready.pop()
        order.append(d)
        for k in range(len(net.corridors)):
            if net.entry_disc[k] == d:
                pending[net.exit_disc[k]] -= 1
                if pending[net.exit_disc[k]] == 0:
                    ready.append(net.exit_disc[k])
    counts = {}
    for i, o in enumerate(net.origins):
        ways = dict.fromkeys(range(net.num_discs), 0)
        ways[o] = 1
        for d in order:
            for k in range(len(net.corridors)):
                if net.entry_disc[k] == d:
                    ways[net.exit_disc[k]] += ways[d]
        for j, t in enumerate(net.destinations):
            counts[i, j] = ways[t]
    return counts


def all_networks():
    return [net for net, *_ in random_networks(200, 1)] + [network(n) for n in LAYOUTS]


def test_every_path_is_connected_from_its_origin_to_its_destination():
    for net in all_networks():
        for i, path in enumerate(net.paths):
            seq = path.corridors
            assert net.entry_disc[seq[0]] == net.origins[path.origin]
            assert net.exit_disc[seq[-1]] == net.destinations[path.destination]
            for a, b in zip(seq, seq[1:], strict=False):
                assert net.exit_disc[a] == net.entry_disc[b]
                np.testing.assert_allclose(net.corridors[a].exit_center,
                                           net.corridors[b].entry_center, atol=1e-9)
                np.testing.assert_allclose(net.corridors[a].exit_normal,
                                           net.corridors[b].entry_normal, atol=1e-9)
            assert net.route(i).corridors == tuple(net.corridors[k] for k in seq)
        found = {}
        for p in net.paths:
            found[p.origin, p.destination] = found.get((p.origin, p.destination), 0) + 1
        assert found == {key: n for key, n in count_paths(net).items() if n}
        assert len(set(net.paths)) == len(net.paths)


def test_branches_leave_and_reach_junctions_apart():
    """At full difficulty a side chain's torus bends at least 90 degrees away from the trunk's
    corridor, so the corridors leaving a split end more than a tube width apart, and those
    reaching a merge start so."""
    rng = np.random.default_rng(2)
    for _ in range(300):
        net = make_network(7, 1, 1, rng=rng, test=bool(rng.random() < 0.5))
        for d in net.split_discs:
            out = [c.exit_center for k, c in enumerate(net.corridors) if net.entry_disc[k] == d]
            assert math.dist(*out) > 2 * R
        for d in net.merge_discs:
            into = [c.entry_center for k, c in enumerate(net.corridors) if net.exit_disc[k] == d]
            assert math.dist(*into) > 2 * R


def test_layouts():
    expected = {"net-merge": (2, 1, 5, [3, 3]), "net-split": (1, 2, 5, [3, 3]),
                "net-diamond": (1, 1, 12, [7, 7])}
    for name, (origins, destinations, corridors, lengths) in expected.items():
        net = network(name)
        assert (len(net.origins), len(net.destinations), len(net.corridors)) == (
            origins, destinations, corridors)
        assert [len(p.corridors) for p in net.paths] == lengths
        for c in net.corridors:
            assert c.radius == R
            if c.kind == TORUS:
                assert c.mu == pytest.approx(0.0, abs=1e-12) and c.major == 7.5
            else:
                assert c.length == 20.0
            # flat: every disc at z = 12, every normal horizontal
            assert c.entry_center[2] == c.exit_center[2] == 12.0
            assert c.entry_normal[2] == pytest.approx(0.0, abs=1e-15)
        assert network(name) is not network(name)   # a fresh copy each time
    merge, split, diamond = network("net-merge"), network("net-split"), network("net-diamond")
    assert merge.merge_discs == (4,) and merge.split_discs == ()
    assert split.split_discs == (1,) and split.merge_discs == ()
    assert diamond.split_discs == (1,) and diamond.merge_discs == (10,)
    assert [net.route(q).spec for net in (merge, split, diamond) for q in range(2)] == [
        "ctc", "ctc", "ctc", "ctc", "cttcttc", "cttcttc"]
    np.testing.assert_array_equal(diamond.disc_center[10], [50.0, 0.0, 12.0])
    # the lanes feeding the merge and leaving the split are two tube widths apart or more
    assert math.dist(merge.corridors[0].exit_center, merge.corridors[2].exit_center) > 4 * R
    assert math.dist(split.corridors[2].entry_center, split.corridors[4].entry_center) > 4 * R
    # the diamond's branches are mirror images in y = 0
    for a, b in zip(diamond.corridors[1:6], diamond.corridors[6:11], strict=True):
        np.testing.assert_allclose(a.centerline(0.5) * [1, -1, 1], b.centerline(0.5),
                                   atol=1e-12)


def test_no_junction_network_is_make_route():
    for seed in range(20):
        net = make_network(5, rng=np.random.default_rng(seed), difficulty=0.6)
        route = make_route(5, rng=np.random.default_rng(seed), difficulty=0.6)
        assert len(net.paths) == 1 and net.paths[0].corridors == tuple(range(5))
        for a, b in zip(net.corridors, route.corridors, strict=True):
            assert repr(a) == repr(b)


def packed_arrays(net):
    packed = PackedNetworks.of([net])
    out = {name: value for name, value in packed.corridors.arrays().items()}
    out.update(paths=packed.paths, origin_center=packed.origin_center,
               origin_frame=packed.origin_frame)
    return out


def test_make_network_is_deterministic_for_a_seed():
    for seed in range(10):
        a = make_network(9, 2, 2, rng=np.random.default_rng(seed))
        b = make_network(9, 2, 2, rng=np.random.default_rng(seed))
        c = make_network(9, 2, 2, rng=np.random.default_rng(seed + 100))
        assert a.entry_disc == b.entry_disc and a.exit_disc == b.exit_disc
        arrays_a, arrays_b, arrays_c = packed_arrays(a), packed_arrays(b), packed_arrays(c)
        assert all(np.array_equal(arrays_a[k], arrays_b[k]) for k in arrays_a)
        assert not np.array_equal(arrays_a["anchor"], arrays_c["anchor"])


@pytest.mark.parametrize("spec, test", [(1, False), (4, False), ("cttc", True), (7, True)])
def test_a_chain_packs_exactly_as_its_route(spec, test):
    k = len(spec) if isinstance(spec, str) else spec
    drawn = PackedRoutes(100, k)
    drawn.draw(np.arange(100), spec, rng=np.random.default_rng(k), difficulty=0.7, test=test,
               sampling=CorridorSampling())
    for b in range(100):
        route = drawn.route(b)
        today = PackedRoutes(1, k)
        today.set_route(np.array([0]), route)
        packed = PackedNetworks.of([Network.from_route(route)])
        for name, value in today.arrays().items():
            assert np.array_equal(getattr(packed.corridors, name), value), name
        np.testing.assert_array_equal(packed.corridors.shape_table(), today.shape_table())
        np.testing.assert_array_equal(packed.paths, [[np.arange(k)]])
        assert packed.path_length.tolist() == [[k]]
        np.testing.assert_array_equal(packed.origin_frame[:, 0], today.entry_frame)
        np.testing.assert_array_equal(packed.origin_center[:, 0], today.entry_center[:, 0])
        # and within rounding of the generator's own arrays (the objects' round trip)
        for name, value in drawn.arrays().items():
            np.testing.assert_allclose(getattr(packed.corridors, name)[0], value[b],
                                       atol=1e-12, err_msg=name)


def test_packed_networks_match_the_objects():
    nets = all_networks()[:60]
    packed = PackedNetworks.of(nets)
    c = packed.corridors.num_corridors
    rng = np.random.default_rng(3)
    for b, net in enumerate(nets):
        assert packed.num_corridors[b] == len(net.corridors)
        assert packed.num_paths[b] == len(net.paths)
        assert packed.num_origins[b] == len(net.origins)
        for q, path in enumerate(net.paths):
            n = len(path.corridors)
            assert packed.paths[b, q, :n].tolist() == list(path.corridors)
            assert (packed.paths[b, q, n:] == c).all()
            assert (packed.path_length[b, q], packed.path_origin[b, q],
                    packed.path_destination[b, q]) == (n, path.origin, path.destination)
        assert (packed.paths[b, len(net.paths):] == c).all()
        for o, disc in enumerate(net.origins):
            np.testing.assert_array_equal(packed.origin_center[b, o], net.disc_center[disc])
            np.testing.assert_array_equal(packed.origin_frame[b, o],
                                          frames_from_axes(net.disc_normal[disc][None])[0])
        # the packed corridor rows measure what the objects measure
        for k, corridor in enumerate(net.corridors):
            p = corridor.centerline(rng.uniform(-0.1, 1.1, 50)) + rng.normal(0, 1.5, (50, 3))
            local = packed.corridors.local_at(np.full(50, b), np.full(50, k))
            m = measure(local, p)
            np.testing.assert_allclose(m.wall, corridor.wall_distance(p), atol=1e-9)
            np.testing.assert_allclose(m.progress, corridor.progress(p), atol=1e-9)
            assert (m.inside == corridor.contains(p)).all()
        assert (packed.corridors.shape_table()[b, c] == 0).all()   # the padding's row


def test_uav_paths_gathers_as_a_loop_does():
    nets = all_networks()[:40]
    packed = PackedNetworks.of(nets)
    rng = np.random.default_rng(4)
    index = np.stack([assign_paths(net, 9, rng).path for net in nets])
    got = packed.uav_paths(index)
    assert got.corridors.shape == (len(nets), 9, packed.paths.shape[2])
    for b, net in enumerate(nets):
        for i in range(9):
            path = net.paths[index[b, i]]
            n = len(path.corridors)
            assert got.corridors[b, i, :n].tolist() == list(path.corridors)
            assert (got.corridors[b, i, n:] == packed.corridors.num_corridors).all()
            assert (got.length[b, i], got.origin[b, i], got.destination[b, i]) == (
                n, path.origin, path.destination)


def test_assign_paths_shares_out_evenly_and_is_seeded():
    for net in all_networks():
        for n in (1, 5, 36):
            a = assign_paths(net, n, np.random.default_rng(5))
            b = assign_paths(net, n, np.random.default_rng(5))
            assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
            for i in range(n):
                path = net.paths[a.path[i]]
                assert (path.origin, path.destination) == (a.origin[i], a.destination[i])
            per_origin = np.bincount(a.origin, minlength=len(net.origins))
            assert per_origin.max() - per_origin.min() <= 1
            assert per_origin.sum() == n
            for o in range(len(net.origins)):
                mine = [q for q, p in enumerate(net.paths) if p.origin == o]
                taken = np.bincount(a.path[a.origin == o], minlength=len(net.paths))[mine]
                assert taken.max() - taken.min() <= 1


def test_a_chain_assigns_without_drawing():
    rng = np.random.default_rng(6)
    net = Network.from_route(make_route("cttc", rng=rng))
    state = rng.bit_generator.state
    a = assign_paths(net, 7, rng)
    assert rng.bit_generator.state == state
    assert not (a.origin.any() or a.destination.any() or a.path.any())


def two_chains():
    """Two separate lanes: discs 0 -> 1 and 2 -> 3."""
    return (Cylinder((10, 0, 12), (1, 0, 0), 2.0, 20.0),
            Cylinder((10, 30, 12), (1, 0, 0), 2.0, 20.0))


def half_ring(begin, end):
    return PartialTorus((0, 0, 12), (0, 0, 1), (*begin, 12), (*end, 12), 2.0)


def shifted(c, dx):
    return Cylinder(c.anchor + [dx, 0, 0], c.direction, c.radius, c.length)


def bad_inputs():
    merge = network("net-merge")
    lanes = two_chains()
    return [
        ("unknown layout", lambda: network("net-star"), "unknown network layout 'net-star'"),
        ("unreachable pair", lambda: Network(lanes, (0, 2), (1, 3)).paths_between(0, 1),
         "destination disc_3 is unreachable from origin disc_0"),
        ("origin reaches no destination", lambda: Network(lanes, (0, 2), (1, 3),
                                                          destinations=(3,)),
         "origin disc_0 has no path to a destination"),
        ("destination reached by no origin", lambda: Network(lanes, (0, 2), (1, 3),
                                                             origins=(0,)),
         "destination disc_3 is unreachable from every origin"),
        ("disc mismatch", lambda: Network(merge.corridors[:4] + (shifted(merge.corridors[4],
                                                                         0.01),),
                                          merge.entry_disc, merge.exit_disc),
         r"corridor_4: entry disc does not meet disc_4 of corridor_1 \(centre gap 0.01"),
        ("radius mismatch", lambda: Network(
            (lanes[0], Cylinder((30, 0, 12), (1, 0, 0), 2.5, 20.0)), (0, 1), (1, 2)),
         "corridor_1: radius 2.5 differs from corridor_0's 2 at disc_1"),
        ("path not connected", lambda: Network(merge.corridors, merge.entry_disc,
                                               merge.exit_disc, paths=((0, 1, 4), (2, 4))),
         r"path \[2, 4\] is not connected: corridor_2 ends at disc_3, corridor_4 starts at "
         "disc_4"),
        ("origin without a path", lambda: Network(merge.corridors, merge.entry_disc,
                                                  merge.exit_disc, paths=((0, 1, 4),)),
         "origin disc_1 has no path to a destination"),
        ("path not from an origin", lambda: Network(merge.corridors, merge.entry_disc,
                                                    merge.exit_disc, paths=((1, 4),)),
         r"path \[1, 4\] starts at disc_2, which is not an origin"),
        ("path corridor number", lambda: Network(merge.corridors, merge.entry_disc,
                                                 merge.exit_disc, paths=((0, 1, 9),)),
         r"path \[0, 1, 9\]: 9 is not a corridor number in 0..4"),
        ("destination on no path", lambda: Network(network("net-split").corridors,
                                                   (0, 1, 2, 1, 3), (1, 2, 4, 3, 5),
                                                   paths=((0, 1, 2),)),
         "destination disc_5 is reached by none of the paths"),
        ("repeated path", lambda: Network(lanes, (0, 2), (1, 3), paths=((0,), (1,), (0,))),
         "paths lists the same path twice"),
        ("cycle", lambda: Network((half_ring((0, -7), (0, 7)), half_ring((0, 7), (0, -7))),
                                  (0, 1), (1, 0)),
         "the corridors form a cycle through disc_"),
        ("self loop", lambda: Network(lanes[:1], (0,), (0,)), "corridor_0 starts and ends at "
                                                               "disc_0"),
        ("unused disc", lambda: Network(lanes, (0, 3), (1, 4)), "disc_2 is used by no corridor"),
        ("disc count", lambda: Network(lanes, (0,), (1, 3)), "entry_disc has 1 disc numbers for "
                                                             "2 corridors"),
        ("negative disc", lambda: Network(lanes, (0, -2), (1, 3)), "entry_disc holds -2"),
        ("not a corridor", lambda: Network(("lane",), (0,), (1,)), "corridor_0 is a str"),
        ("no corridor", lambda: Network((), (), ()), "at least one corridor"),
        ("origin starts nothing", lambda: Network(lanes, (0, 2), (1, 3), origins=(0, 1)),
         "origin disc_1 starts no corridor"),
        ("origin listed twice", lambda: Network(lanes, (0, 2), (1, 3), origins=(0, 0)),
         r"origins list a disc twice: \[0, 0\]"),
        ("pair index", lambda: merge.paths_between(2, 0), r"origin 2 is not in 0..1"),
        ("too few corridors", lambda: make_network(4, 1, 1, rng=np.random.default_rng(0)),
         "corridors=4 is too few for 1 merges and 1 splits: it needs at least 5"),
        ("negative merges", lambda: make_network(4, -1, rng=np.random.default_rng(0)),
         "make_network merges must be an integer >= 0"),
        ("corridor count type", lambda: make_network(2.5, rng=np.random.default_rng(0)),
         "make_network corridors must be an integer >= 1"),
        ("packing too small", lambda: PackedNetworks(1, 3, 2, 3, 2).set_network(
            np.array([0]), merge), "the network has 5 corridors, the packing holds 3"),
        ("num_uavs", lambda: assign_paths(merge, 0, np.random.default_rng(0)),
         "num_uavs must be a positive integer"),
    ]


@pytest.mark.parametrize("case", bad_inputs(), ids=lambda case: case[0])
def test_bad_input_is_one_line_value_error(case):
    _, call, message = case
    with pytest.raises(ValueError, match=message) as err:
        call()
    assert "\n" not in str(err.value)
