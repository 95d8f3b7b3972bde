"""net-city: the two-layer city network (sizes, sequential merges, a diamond, torus ramps,
clear tubes away from junctions), its scenario and shipped scene, the scripted policy
flying it under Poisson departures, and the net-city figure's cells."""

from __future__ import annotations

import itertools
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import mjcorridor as mjc
from mjcorridor import scene
from mjcorridor.batch import ARRIVED, CorridorBatch
from mjcorridor.config import TrafficConfig
from mjcorridor.evaluate import run_episodes
from mjcorridor.geometry import TORUS
from mjcorridor.networks import HEIGHT, MAJOR, RADIUS, UPPER, network
from mjcorridor.obstacles import MOBILE, STATIC

ASSETS = Path(__file__).resolve().parents[1] / "assets" / "scenes"
CITY = network("net-city")


def shared_discs(net, a: int, b: int) -> set[int]:
    return {net.entry_disc[a], net.exit_disc[a]} & {net.entry_disc[b], net.exit_disc[b]}


def test_net_city_has_18_corridors_and_8_origin_destination_pairs():
    assert len(CITY.corridors) >= 18
    pairs = {(p.origin, p.destination) for p in CITY.paths}
    assert len(pairs) >= 8
    assert (len(CITY.corridors), len(CITY.origins), len(CITY.destinations), len(pairs),
            len(CITY.paths)) == (29, 4, 3, 12, 21)
    # every origin reaches every destination
    assert pairs == set(itertools.product(range(4), range(3)))
    assert all(c.radius == RADIUS for c in CITY.corridors)


def test_a_path_crosses_at_least_two_merges_in_sequence():
    crossed = [[CITY.exit_disc[k] for k in p.corridors if CITY.exit_disc[k] in CITY.merge_discs]
               for p in CITY.paths]
    assert max(map(len, crossed)) == 4     # origin B: M1, M2, the diamond's end, M3
    assert sum(len(c) >= 2 for c in crossed) >= 2


def test_a_split_whose_branches_reconverge_at_a_merge():
    """Two paths of one origin-destination pair that share their corridors up to a split
    disc and after a merge disc, and use disjoint corridors in between."""
    found = []
    for p, q in itertools.combinations(CITY.paths, 2):
        if (p.origin, p.destination) != (q.origin, q.destination):
            continue
        head = next(i for i, (a, b) in enumerate(zip(p.corridors, q.corridors, strict=False))
                    if a != b)
        tail = next(i for i, (a, b) in enumerate(zip(p.corridors[::-1], q.corridors[::-1],
                                                     strict=False)) if a != b)
        middle_p, middle_q = p.corridors[head:len(p.corridors) - tail], \
            q.corridors[head:len(q.corridors) - tail]
        assert not set(middle_p) & set(middle_q)
        split = CITY.entry_disc[middle_p[0]]
        merge = CITY.exit_disc[middle_p[-1]]
        assert split == CITY.entry_disc[middle_q[0]] and merge == CITY.exit_disc[middle_q[-1]]
        found.append((split, merge))
    assert found and all(s in CITY.split_discs and m in CITY.merge_discs for s, m in found)
    # the diamond's two branches end more than a tube width apart from each other
    (split, merge), = set(found)
    branches = [k for k in range(len(CITY.corridors)) if CITY.entry_disc[k] == split]
    assert np.linalg.norm(CITY.corridors[branches[0]].exit_center
                          - CITY.corridors[branches[1]].exit_center) > 2 * RADIUS


def test_torus_ramps_change_altitude_between_two_layers():
    levels = {round(float(z), 9) for z, n in zip(CITY.disc_center[:, 2],
                                                 CITY.disc_normal[:, 2], strict=True)
              if abs(n) < 1e-12}       # discs a horizontal flow crosses
    assert levels == {HEIGHT, UPPER} and UPPER - HEIGHT == 2 * MAJOR
    ramps = [k for k, c in enumerate(CITY.corridors)
             if c.kind == TORUS and abs(c.axis[2]) < 1e-12]    # a horizontal axis: climbs
    assert len(ramps) == 6
    for k in ramps:
        c = CITY.corridors[k]
        assert abs(c.exit_center[2] - c.entry_center[2]) == pytest.approx(MAJOR)
        mid = c.centerline(np.array([0.5]))[0]
        assert min(c.entry_center[2], c.exit_center[2]) < mid[2] < max(c.entry_center[2],
                                                                        c.exit_center[2])
    up = [p for p in CITY.paths
          if CITY.corridors[p.corridors[0]].entry_center[2] == HEIGHT
          and CITY.corridors[p.corridors[-1]].exit_center[2] == UPPER]
    down = [p for p in CITY.paths
            if CITY.corridors[p.corridors[0]].entry_center[2] == UPPER
            and CITY.corridors[p.corridors[-1]].exit_center[2] == HEIGHT]
    assert up and down


def test_flow_is_continuous_through_every_junction_disc():
    """Probes on both sides of each junction disc: just downstream inside every corridor
    leaving it, just upstream inside every corridor reaching it, and not beyond."""
    for d in CITY.merge_discs + CITY.split_discs:
        n, c = CITY.disc_normal[d], CITY.disc_center[d]
        out = [k for k in range(len(CITY.corridors)) if CITY.entry_disc[k] == d]
        into = [k for k in range(len(CITY.corridors)) if CITY.exit_disc[k] == d]
        assert len(out) + len(into) >= 3
        assert all(CITY.corridors[k].contains(c + 1e-3 * n) for k in out)
        assert all(CITY.corridors[k].contains(c - 1e-3 * n) for k in into)
        assert not any(CITY.corridors[k].contains(c + 2e-3 * n) for k in into)
        assert not any(CITY.corridors[k].contains(c - 2e-3 * n) for k in out)


def test_tubes_touch_only_near_the_disc_their_corridors_share():
    """Centrelines sampled every ~0.03: corridors with no disc in common stay more than
    2r + d_safe apart; those sharing a disc come within 2r (their tubes overlap) only within
    R + r of it (a lane and a quarter torus leaving one disc part about 8.7 from it)."""
    d_safe = mjc.EnvConfig().limits.d_safe
    s = np.linspace(0.0, 1.0, 801)
    points = [c.centerline(s) for c in CITY.corridors]
    for a, b in itertools.combinations(range(len(points)), 2):
        gaps = np.linalg.norm(points[a][:, None] - points[b][None], axis=-1)
        discs = shared_discs(CITY, a, b)
        if not discs:
            assert gaps.min() > 2 * RADIUS + d_safe, (a, b)
            continue
        ia, ib = np.nonzero(gaps < 2 * RADIUS)
        reach = [min(np.linalg.norm(p - CITY.disc_center[d]) for d in discs)
                 for p in np.concatenate([points[a][ia], points[b][ib]])]
        assert max(reach, default=0.0) < MAJOR + RADIUS, (a, b)


def test_net_city_scenario_scales_htransrl_obstacles():
    preset = mjc.scenario("net-city")
    assert preset.route == "net-city" and preset.test
    assert (preset.config.obstacles.static, preset.config.obstacles.mobile) == (12, 6)
    level = mjc.scenario("htransrl-l21").config.obstacles
    assert replace(preset.config.obstacles, static=level.static, mobile=level.mobile) == level
    batch = CorridorBatch(3, 8, scenario="net-city", seed=0)
    batch.reset(0)
    assert batch.obstacle_kinds.tolist() == [STATIC] * 12 + [MOBILE] * 6
    corridor = batch._obstacles.corridor[:, :12]
    assert ((corridor >= 0) & (corridor < 29)).all()
    assert all(len(set(row)) == 12 for row in corridor.tolist())   # distinct corridors


def test_shipped_scene_is_net_city():
    path = ASSETS / "net-city.xml"
    loaded, obstacles = scene.load_scene(path)
    assert obstacles is not None and obstacles.config == mjc.scenario("net-city").config.obstacles
    assert (loaded.entry_disc, loaded.exit_disc, loaded.paths) == (
        CITY.entry_disc, CITY.exit_disc, CITY.paths)
    for a, b in zip(loaded.corridors, CITY.corridors, strict=True):
        np.testing.assert_allclose(a.entry_center, b.entry_center, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.exit_normal, b.exit_normal, rtol=0, atol=1e-12)
    assert scene.stale_meshes(path, loaded) == []


def test_scripted_policy_flies_net_city_at_low_density():
    """Poisson departures at 0.03 per step from each origin (about 15 airborne) for 400
    steps: every origin departs, every destination is reached, and the flights that
    ended arrived."""
    config = replace(mjc.scenario("net-city").config,
                     traffic=TrafficConfig(schedule="poisson", rate=0.03, continuous=True,
                                           horizon=400))
    batch = CorridorBatch(2, 24, "net-city", config=config, test=True)
    _, _, records = run_episodes(mjc.ScriptedPolicy(config), batch, seed=3)
    origin = batch.origins[records.world, records.slot]
    destination = batch.destinations[records.world, records.slot]
    departed = records.departed
    assert set(origin[departed].tolist()) == {0, 1, 2, 3}
    arrived = records.outcome == ARRIVED
    assert set(destination[arrived].tolist()) == {0, 1, 2}
    finished = departed & ~records.censored
    assert finished.sum() >= 30
    assert arrived[finished].mean() >= 0.9
    assert (records.travel[arrived] >= 60).all()    # origin D's shortest path: 83.6 long

