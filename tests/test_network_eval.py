"""Evaluation on corridor networks (docs/design.md section 13): per origin-destination counts
against a plain loop over UAVs, junction conflicts at hand-placed collisions, the network
scenarios, and the networks figure of eval.arrival (reproducible, resumable)."""

import csv

import numpy as np
import pytest

import mjcorridor as mjc
from mjcorridor import shipped
from mjcorridor.batch import ARRIVED, COLLIDED, FLYING
from mjcorridor.evaluate import (
    JUNCTION_REACH,
    OUTCOMES,
    junction_results,
    pair_results,
    run_episodes,
)
from mjcorridor.evaluation import arrival
from mjcorridor.networks import Network

COAST = [0.0, 0.5, 0.5]          # zero acceleration


def test_network_scenarios_fly_their_layouts():
    for name, layout in (("net-merge", "net-merge"), ("net-split", "net-split"),
                         ("net-diamond", "net-diamond"), ("net-diamond-obstacles", "net-diamond")):
        preset = mjc.scenario(name)
        assert preset.route == layout and preset.description and preset.source
        batch = mjc.CorridorBatch(2, preset.num_uavs, scenario=name, seed=0)
        batch.reset()
        assert batch.network is not None
        assert len(batch.network.corridors) == len(mjc.networks.network(layout).corridors)
        assert (batch.status == FLYING).all()
    obstacles = mjc.scenario("net-diamond-obstacles").config
    assert (obstacles.obstacles.static, obstacles.obstacles.mobile) == (4, 3)
    assert obstacles.observation.max_neighbors == 10 and obstacles.observation.token_types
    assert mjc.scenario("net-diamond-obstacles").num_uavs == 36
    assert not mjc.scenario("net-diamond").config.obstacles.count
    env = mjc.parallel_env(scenario="net-diamond-obstacles", num_uavs=6, seed=0)
    obs, _ = env.reset(seed=0)
    assert obs["uav_0"]["neighbors"].shape == (10, 10)


def plain_pairs(network, status, flight, origins, destinations):
    """{(origin, destination): (uavs, {outcome: count}, summed travel of the arrived)} by a
    loop over every UAV of every episode."""
    out = {}
    for e in range(status.shape[0]):
        for i in range(status.shape[1]):
            key = (int(origins[e, i]), int(destinations[e, i]))
            uavs, counts, travel = out.get(key, (0, dict.fromkeys(dict(OUTCOMES), 0), 0))
            name = {code: n for n, code in OUTCOMES}[int(status[e, i])]
            counts = {**counts, name: counts[name] + 1}
            travel += int(flight[e, i]) if status[e, i] == ARRIVED else 0
            out[key] = (uavs + 1, counts, travel)
    return out


@pytest.mark.parametrize("layout", ["net-merge", "net-split"])
def test_pair_counts_match_a_loop_over_uavs_and_sum_to_the_overall_counts(layout):
    episodes, size, uavs, seed = 6, 3, 12, 4
    result = mjc.evaluate(mjc.ScriptedPolicy(), route=layout, num_uavs=uavs, episodes=episodes,
                          num_worlds=size, seed=seed)
    # the same episodes again, by hand: evaluate's chunk seeds, one batch per chunk size
    batch = mjc.CorridorBatch(size, uavs, layout, test=True)
    ends = []
    for chunk_seed in np.random.SeedSequence(seed).generate_state(episodes // size):
        status, flight, _ = run_episodes(mjc.ScriptedPolicy(), batch, int(chunk_seed))
        ends.append((status, flight, batch.origins.copy(), batch.destinations.copy()))
    status, flight, origins, destinations = (np.concatenate(a) for a in zip(*ends, strict=True))
    assert result.arrival_rate == pytest.approx((status == ARRIVED).mean())
    expected = plain_pairs(batch.network, status, flight, origins, destinations)
    assert len(result.pairs) == len(expected) == 2
    for p in result.pairs:
        n, counts, travel = expected[(p.origin, p.destination)]
        assert p.uavs == n > 0
        assert {name: getattr(p, name) for name, _ in OUTCOMES} == counts
        assert p.arrival_rate == pytest.approx(counts["arrived"] / n)
        assert p.collision_rate == pytest.approx(counts["collided"] / n)
        assert p.mean_travel_time == pytest.approx(travel / counts["arrived"])
        assert (p.origin_disc, p.destination_disc) == (batch.network.origins[p.origin],
                                                       batch.network.destinations[p.destination])
    total = uavs * episodes
    assert sum(p.uavs for p in result.pairs) == total
    for name, rate in (("arrived", result.arrival_rate), ("collided", result.collision_rate),
                       ("breached", result.breach_rate), ("obstacle", result.obstacle_rate),
                       ("timeout", result.timeout_rate)):
        assert sum(getattr(p, name) for p in result.pairs) == round(rate * total), name
    assert result.pairs == pair_results(batch.network, status, flight, origins, destinations)


def test_a_route_has_no_pairs_or_junctions_and_a_chain_network_one_pair():
    route = mjc.evaluate(mjc.ScriptedPolicy(), route="cttc", num_uavs=4, episodes=4)
    assert route.pairs == () and route.junctions == () and route.conflicts() == 0
    assert set(route.as_dict()) == {
        "route", "num_uavs", "episodes", "mode", "arrival_rate", "collision_rate",
        "breach_rate", "timeout_rate", "mean_travel_time", "obstacle_rate", "pairs",
        "junctions", "safety", "uav_steps", "intervention_rate", "mean_correction",
        "infeasible_steps", "violation_episodes", "first_violation_median",
        "first_violation_observed", "min_pair", "min_wall", "min_obstacle"}
    chain = Network.from_route(mjc.make_route("cttc", rng=np.random.default_rng(0), test=True))
    result = mjc.evaluate(mjc.ScriptedPolicy(), route=chain, num_uavs=4, episodes=4)
    assert result.route == "network" and result.junctions == ()
    (pair,) = result.pairs
    assert pair.uavs == 16 and pair.arrival_rate == result.arrival_rate


IDEAL = mjc.EnvConfig(physics=mjc.PhysicsConfig.ideal())


def merge_batch(mode):
    """A net-merge batch of 6 UAVs, reset; the merge disc is disc 4 at (0, 0, 12)."""
    batch = mjc.CorridorBatch(1, 6, route="net-merge", mode=mode, seed=0, config=IDEAL)
    batch.reset()
    assert batch.network.merge_discs == (4,)
    return batch


@pytest.mark.parametrize("mode", ["kinematic", "physics"])
def test_a_collision_at_a_merge_disc_is_a_conflict_there_and_one_far_away_is_not(mode):
    batch = merge_batch(mode)
    net = batch.network
    north = np.flatnonzero(batch.path_index[0] == 0)        # path 0: corridors 0, 1, 4
    south = np.flatnonzero(batch.path_index[0] == 1)        # path 1: corridors 2, 3, 4
    assert [net.paths[q].corridors for q in (0, 1)] == [(0, 1, 4), (2, 3, 4)]
    center = net.disc_center[4]
    reach = JUNCTION_REACH * net.disc_radius[4]
    pos = np.zeros((1, 6, 3))
    index = np.zeros((1, 6), dtype=np.int64)
    # a pair meeting at the merge, each at the end of its own torus (0.3 apart < d_safe)
    pos[0, north[0]], index[0, north[0]] = center + [-0.3, 0.15, 0.0], 1
    pos[0, south[0]], index[0, south[0]] = center + [-0.3, -0.15, 0.0], 1
    # a pair in the trunk just inside the reach, and one just outside it
    for uav, x, y in ((north[1], reach - 0.5, 0.15), (south[1], reach - 0.5, -0.15),
                      (north[2], reach + 0.5, 0.15), (south[2], reach + 0.5, -0.15)):
        pos[0, uav], index[0, uav] = center + [x, y, 0.0], 2
    batch.set_state(positions=pos, velocities=np.zeros((1, 6, 3)), corridor_index=index)
    batch.step(np.tile(COAST, (1, 6, 1)))
    assert (batch.status == COLLIDED).all()
    (merge,) = junction_results(net, batch.status, batch.positions)
    assert (merge.disc, merge.kind, merge.reach) == (4, "merge", reach)
    assert merge.center == tuple(center)
    assert merge.conflicts == 4 and merge.conflict_rate == pytest.approx(4 / 6)
    # the same collisions, all far from the merge: none counted
    batch = merge_batch(mode)
    pos[0, :, 0] += 2 * reach
    batch.set_state(positions=pos, velocities=np.zeros((1, 6, 3)),
                    corridor_index=np.full((1, 6), 2))
    batch.step(np.tile(COAST, (1, 6, 1)))
    assert (batch.status == COLLIDED).all()
    (merge,) = junction_results(net, batch.status, batch.positions)
    assert merge.conflicts == 0


def test_junction_conflicts_take_the_nearest_junction_and_count_only_collisions():
    net = mjc.networks.network("net-diamond")
    assert (net.split_discs, net.merge_discs) == ((1,), (10,))
    split, merge = net.disc_center[1], net.disc_center[10]
    positions = np.array([[split + [1.0, 0, 0], split + [0, 1.0, 0], merge - [2.0, 0, 0],
                           merge + [0, 0, 1.0], split + [0.5, 0, 0]]])
    status = np.array([[COLLIDED, COLLIDED, COLLIDED, ARRIVED, FLYING]])
    found = junction_results(net, status, positions)
    assert [(j.disc, j.kind, j.conflicts) for j in found] == [(1, "split", 2), (10, "merge", 1)]
    # on net-diamond no disc is both a merge and a split: the two kinds add up
    result = mjc.evaluate(mjc.ScriptedPolicy(), route="net-diamond", num_uavs=12, episodes=4)
    assert result.conflicts() == result.conflicts("merge") + result.conflicts("split")
    assert result.conflicts() <= round(result.collision_rate * 48)
    with pytest.raises(ValueError, match="kind must be"):
        result.conflicts("junction")


def test_network_plan_refuses_a_layout_that_does_not_fit_with_a_note():
    policies = shipped.policy_dir()
    cells, notes = arrival.network_plan(
        {"scripted": "scripted", "TransRL-4": str(policies / "transrl-4.pt"),
         "TransRL-obstacles": str(policies / "transrl-obstacles.pt")}, None, 0)
    where = {(c.model, c.scenario) for c in cells}
    assert ("TransRL-4", "net-diamond-obstacles") not in where
    assert ("TransRL-4", "net-diamond") in where and ("scripted", "net-diamond-obstacles") in where
    assert {s for m, s in where if m == "TransRL-obstacles"} == set(arrival.NETWORK_SCENARIOS)
    assert len(notes) == 1
    assert notes[0].startswith("TransRL-4: refused on net-diamond-obstacles")
    assert {c.episodes for c in cells} == {300}
    assert {c.num_uavs for c in cells} == {6, 12, 24, 36}
    # the obstacle policy flies a plain layout in its own observation, with no obstacles
    policy = mjc.load_policy(policies / "transrl-obstacles.pt")
    spec, config, test = arrival.network_setup(policy, "net-diamond")
    assert spec == "net-diamond" and test and not config.obstacles.count
    assert config.observation == policy.env_config.observation


def run_networks(out, *extra):
    return arrival.main(["--figures", "networks", "--episodes", "2", "--workers", "1",
                         "--models", "scripted", "--out", str(out), *extra])


def test_networks_figure_is_reproducible_and_resumes(tmp_path, monkeypatch):
    monkeypatch.setattr(arrival, "NETWORK_UAV_COUNTS", (6,))            # a 2-cell grid
    monkeypatch.setattr(arrival, "NETWORK_SCENARIOS", ("net-merge", "net-diamond-obstacles"))
    run_networks(tmp_path / "a")
    run_networks(tmp_path / "b")
    first = (tmp_path / "a" / "networks.csv").read_text()
    assert first == (tmp_path / "b" / "networks.csv").read_text()
    rows = list(csv.DictReader(first.splitlines()))
    assert [(r["scenario"], r["pair"]) for r in rows] == [
        ("net-merge", "all"), ("net-merge", "disc_0 -> disc_5"), ("net-merge", "disc_1 -> disc_5"),
        ("net-diamond-obstacles", "all"), ("net-diamond-obstacles", "disc_0 -> disc_11")]
    for scenario in ("net-merge", "net-diamond-obstacles"):
        mine = [r for r in rows if r["scenario"] == scenario]
        overall, pairs = mine[0], mine[1:]
        assert int(overall["uavs"]) == 12 == sum(int(p["uavs"]) for p in pairs)
        for k in ("arrival_rate", "collision_rate", "breach_rate", "obstacle_rate"):
            assert float(overall[k]) == pytest.approx(
                sum(float(p[k]) * int(p["uavs"]) for p in pairs) / 12), k
        rates = [float(overall[k]) for k in ("arrival_rate", "collision_rate", "breach_rate",
                                             "obstacle_rate", "timeout_rate")]
        assert sum(rates) == pytest.approx(1.0)
        assert int(overall["merge_conflicts"]) + int(overall["split_conflicts"]) == round(
            float(overall["conflict_rate"]) * 12)
        assert all(p["merge_conflicts"] == "" for p in pairs)
    md = (tmp_path / "a" / "networks.md").read_text()
    assert "## Arrival rate, net-merge" in md
    assert "| scripted | net-diamond-obstacles | 6 | 2 |" in md
    assert "disc_0 -> disc_5: " in md and "3 disc radii (6 at r = 2)" in md
    assert (tmp_path / "a" / "networks.png").stat().st_size > 1000
    # an interrupted sweep: one cell missing; the rerun computes exactly that one, same CSV
    cells = sorted((tmp_path / "a" / "cells").glob("*.json"))
    assert [c.name for c in cells] == ["networks_scripted_net-diamond-obstacles_n6_e2_s0.json",
                                       "networks_scripted_net-merge_n6_e2_s0.json"]
    cells[1].unlink()
    ran, real = [], arrival.run_local

    def spy(todo, models, out, workers):
        ran.extend(todo)
        real(todo, models, out, workers)

    monkeypatch.setattr(arrival, "run_local", spy)
    run_networks(tmp_path / "a")
    assert [c.key + ".json" for c in ran] == [cells[1].name]
    assert (tmp_path / "a" / "networks.csv").read_text() == first
