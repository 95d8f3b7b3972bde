"""net-city: the two-layer city network (sizes, sequential merges, a diamond, torus ramps,
clear tubes away from junctions), its scenario and shipped scene, the scripted policy
flying it under Poisson departures, and the net-city figure's cells."""

from __future__ import annotations

import csv
import itertools
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import mjcorridor as mjc
from mjcorridor import scene
from mjcorridor.batch import ARRIVED, CorridorBatch
from mjcorridor.config import SafetyConfig, TrafficConfig
from mjcorridor.evaluate import run_episodes
from mjcorridor.evaluation import city
from mjcorridor.evaluation.intervals import wilson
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
    """Centrelines sampled every 0.07 or less: corridors with no disc in common stay more
    than 2r + d_safe apart; those sharing a disc come within 2r (their tubes overlap) only
    within R + r of it (a lane and a quarter torus leaving one disc part about 8.7 from it)."""
    d_safe = mjc.EnvConfig().limits.d_safe
    s = np.linspace(0.0, 1.0, 301)
    points = [c.centerline(s) for c in CITY.corridors]
    for a, b in itertools.combinations(range(len(points)), 2):
        gaps = np.linalg.norm(points[a][:, None] - points[b][None], axis=-1)
        discs = sorted(shared_discs(CITY, a, b))
        if not discs:
            assert gaps.min() > 2 * RADIUS + d_safe, (a, b)
            continue
        ia, ib = np.nonzero(gaps < 2 * RADIUS)
        close = np.concatenate([points[a][ia], points[b][ib]])     # (M, 3)
        reach = np.linalg.norm(close[:, None] - CITY.disc_center[discs], axis=-1).min(axis=1)
        assert reach.max(initial=0.0) < MAJOR + RADIUS, (a, b)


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



# ---------------------------------------------------------------------- the figure


def test_inflow_is_sized_by_each_origins_free_flight_time():
    v_max = mjc.EnvConfig().limits.v_max
    times = []
    for o in range(len(CITY.origins)):        # a plain loop over the paths
        lengths = []
        for p in CITY.paths:
            if p.origin == o:
                lengths.append(sum(CITY.corridors[k].centerline_length for k in p.corridors))
        times.append(sum(lengths) / len(lengths) / v_max)
    np.testing.assert_allclose(city.free_flight_times(CITY, v_max), times, rtol=1e-12)
    for n in city.AIRBORNE:
        rate = city.inflow_for(n, CITY, v_max)
        assert rate * sum(times) == pytest.approx(n)
        slots = city.slots_for(n, CITY, v_max)
        assert slots % 4 == 0 and slots // 4 >= city.SLOT_FACTOR * rate * max(times)


def test_about_n_fly_at_once_at_the_sized_inflow():
    """The scripted policy at N = 20: the mean count flying over the measured window is
    near 20 (its flights are a little slower than free flight)."""
    row = city.run_cell(city.Cell("scripted", 20, "none", 0, 3, 500, 200, 200, 0), "scripted")
    airborne = row["airborne_sum"] / row["window_steps"]
    assert 0.8 * 20 < airborne < 1.3 * 20
    assert row["measured"] >= 30 and row["arrived"] >= 0.8 * row["measured"]
    assert row["slot_bound"] == 0


def test_figure_rows_sum_their_chunks_with_wilson_intervals():
    base = dict(model="scripted", airborne=40, safety="none", worlds=1, horizon=700,
                warmup=250, cooldown=250, seed=0, fingerprint="f", rate=0.08, slots=40,
                min_pair=1.0, min_wall=0.5, min_obstacle=2.0)
    counts = [dict(measured=50, arrived=45, collided=2, breached=1, obstacle=1, timeout=0,
                   unfinished=1, slot_bound=0, travel_sum=45 * 140.0, airborne_sum=8000,
                   window_steps=200, uav_steps=8000, changed=0, infeasible=0),
              dict(measured=30, arrived=30, collided=0, breached=0, obstacle=0, timeout=0,
                   unfinished=0, slot_bound=3, travel_sum=30 * 130.0, airborne_sum=7000,
                   window_steps=200, uav_steps=7000, changed=0, infeasible=0)]
    rows = [{**base, "chunk": c, **n, "min_pair": 1.0 - 0.5 * c} for c, n in enumerate(counts)]
    other = {**rows[0], "safety": "cbf", "changed": 800}
    summary = city.summarise([*rows, other])
    assert [(r["model"], r["safety"]) for r in summary] == [("scripted", "none"),
                                                             ("scripted", "cbf")]
    row = summary[0]
    assert (row["episodes"], row["measured"]) == (2, 80)
    assert row["arrival_rate"] == 75 / 80 and row["violation_rate"] == 4 / 80
    assert (row["arrival_rate_low"], row["arrival_rate_high"]) == wilson(75, 80)
    assert (row["violation_rate_low"], row["violation_rate_high"]) == wilson(4, 80)
    assert row["mean_travel_time"] == pytest.approx((45 * 140 + 30 * 130) / 75)
    assert row["airborne_measured"] == 15000 / 400 and row["slot_bound"] == 3 / 80
    assert row["min_pair"] == 0.5 and row["intervention_rate"] == 0.0
    assert summary[1]["intervention_rate"] == 0.1


def test_cli_writes_the_figure_and_resumes(tmp_path, capsys):
    args = ["--models", "scripted", "--airborne", "12", "--episodes", "1", "--horizon", "90",
            "--warmup", "10", "--cooldown", "30", "--workers", "1", "--out", str(tmp_path)]
    city.main(args)
    assert "2 cell files, 0 already done, 2 to run" in capsys.readouterr().out
    rows = {r["safety"]: r for r in csv.DictReader((tmp_path / "net-city.csv").open())}
    assert set(rows) == {"none", "cbf"}
    assert float(rows["none"]["intervention_rate"]) == 0.0
    assert float(rows["cbf"]["intervention_rate"]) > 0.0     # the filter changed actions
    for r in rows.values():
        assert float(r["arrival_rate_low"]) <= float(r["arrival_rate"]) <= float(
            r["arrival_rate_high"])
    text = (tmp_path / "net-city.md").read_text()
    assert "| scripted+cbf | 12 |" in text and (tmp_path / "net-city.png").stat().st_size
    city.main(args)
    assert "2 already done, 0 to run" in capsys.readouterr().out


@pytest.mark.parametrize(("argv", "match"), [
    (["--horizon", "100", "--warmup", "50", "--cooldown", "50"], "must leave part"),
    (["--models", "TransRL-9"], "--models TransRL-9: not found"),
    (["--filters", "off"], "invalid choice"),
])
def test_cli_refuses_bad_options_in_one_line(tmp_path, capsys, argv, match):
    with pytest.raises(SystemExit):
        city.main([*argv, "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert match in err[-1]
    assert not any(tmp_path.iterdir())


def test_safety_config_is_a_figure_option():
    cfg = city.flight_config(mjc.scenario("net-city").config, 0.1, 500, "cbf")
    assert cfg.safety == SafetyConfig(mode="cbf")
    assert cfg.traffic == TrafficConfig(schedule="poisson", rate=0.1, continuous=True,
                                        horizon=500)
    assert cfg.obstacles == mjc.scenario("net-city").config.obstacles


@pytest.mark.gl
def test_the_overview_frame_shows_every_net_city_tube():
    """As for the other layouts (test_network_render): each corridor's tube tints the pixels
    of its centreline's midpoint in the overview, on both layers (a 3x3 patch: the city's
    tubes are a few pixels wide in a 640x480 overview of all of it)."""
    from test_network_render import _scene_frames

    net, drawn, without, middle = _scene_frames("net-city")
    assert len(without) == len(net.corridors) == 29
    for k, (col, row) in enumerate(middle):
        assert 0 <= col < 640 and 0 <= row < 480, (k, col, row)
        r, c = int(round(row)), int(round(col))
        patch = np.abs(drawn[r - 1:r + 2, c - 1:c + 2] - without[k][r - 1:r + 2, c - 1:c + 2])
        assert patch.sum(axis=-1).min() > 15, k
