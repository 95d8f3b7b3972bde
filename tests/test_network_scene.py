"""Corridor networks in MJCF scenes: the graph in <custom>, round trips, flying a network
scene, regen keeping the graph, and one-line errors for bad edits (nothing written)."""

from __future__ import annotations

import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

from mjcorridor import cli, names, scene
from mjcorridor.batch import CorridorBatch
from mjcorridor.config import ObstacleConfig, SpawnConfig
from mjcorridor.networks import LAYOUTS, Network, make_network, network
from mjcorridor.obstacles import ObstacleState, draw
from mjcorridor.scenarios import scenario
from mjcorridor.scene.__main__ import main as scene_cli
from mjcorridor.scene.obstacles import from_state, packed_corridors

ASSETS = Path(__file__).resolve().parents[1] / "assets" / "scenes"


def assert_same_network(a: Network, b: Network) -> None:
    """Same corridors (type and every stored field, to float precision), discs and paths."""
    assert len(a.corridors) == len(b.corridors)
    for ca, cb in zip(a.corridors, b.corridors, strict=True):
        (kind_a, fields_a), (kind_b, fields_b) = (scene.corridor_fields(c) for c in (ca, cb))
        assert kind_a == kind_b and fields_a.keys() == fields_b.keys()
        for field in fields_a:
            np.testing.assert_allclose(fields_a[field], fields_b[field], rtol=0, atol=1e-12)
    assert (a.entry_disc, a.exit_disc) == (b.entry_disc, b.exit_disc)
    assert (a.origins, a.destinations, a.paths) == (b.origins, b.destinations, b.paths)
    np.testing.assert_allclose(a.disc_center, b.disc_center, rtol=0, atol=1e-12)


def _set(path: Path, name: str, data: str | None) -> None:
    """Replace the data of the custom numeric `name` (None: delete the element)."""
    pattern = rf'<numeric name="{name}" data="[^"]*"\s*/>' if data is None else \
        rf'(<numeric name="{name}" data=")[^"]*(")'
    text, count = re.subn(pattern, "" if data is None else rf"\g<1>{data}\g<2>",
                          path.read_text())
    assert count == 1, f"{name} not found in {path}"
    path.write_text(text)


def _files(path: Path) -> dict[str, bytes]:
    """The scene XML and its meshes, by name."""
    out = {path.name: path.read_bytes()}
    out.update({p.name: p.read_bytes() for p in path.with_name(f"{path.stem}_meshes").iterdir()})
    return out


@pytest.mark.parametrize("name", sorted(LAYOUTS))
def test_network_scene_round_trip_and_regen_keep_the_graph(tmp_path, name):
    built = network(name)
    path = scene.save(built, 4, tmp_path / f"{name}.xml")
    loaded, obstacles = scene.load_scene(path)
    assert isinstance(loaded, Network) and obstacles is None
    assert_same_network(loaded, built)
    assert scene.stale_meshes(path, loaded) == []
    assert isinstance(scene.regen(path), Network)
    assert_same_network(scene.load_scene(path)[0], built)
    text = path.read_text()
    for k in range(len(built.corridors)):
        assert f'name="corridor_{k}_entry_disc" data="{built.entry_disc[k]}"' in text
    assert f'name="network_path_1" data="{" ".join(map(str, built.paths[1].corridors))}"' in text


@pytest.mark.parametrize("name", sorted(LAYOUTS))
def test_scene_discs_and_uavs_stand_where_the_network_puts_them(tmp_path, name):
    net = network(name)
    path = scene.save(net, 5, tmp_path / "n.xml")
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    for d in range(net.num_discs):
        site = model.site(names.disc(d))
        np.testing.assert_allclose(data.site_xpos[site.id], net.disc_center[d], atol=1e-9)
        normal = data.site_xmat[site.id].reshape(3, 3)[:, 2]   # a cylinder site's axis
        assert abs(normal @ net.disc_normal[d]) == pytest.approx(1.0)
        assert model.site_size[site.id][0] == pytest.approx(net.disc_radius[d])
    assert model.nsite == net.num_discs
    spawn = SpawnConfig()
    for i in range(5):      # UAV i just inside origin i % O's disc, in the corridor it starts
        disc = net.origins[i % len(net.origins)]
        pos = data.xpos[model.body(names.uav(i)).id]
        depth = (pos - net.disc_center[disc]) @ net.disc_normal[disc]
        assert spawn.depth - 1e-9 <= depth <= spawn.depth + 1e-9 + (
            spawn.max_layers - 1) * spawn.layer_gap
        assert net.corridors[net.entry_disc.index(disc)].contains(pos)


def test_cli_builds_a_network_scene_by_scenario_or_route(tmp_path, capsys):
    for option, name in (("--scenario", "net-diamond"), ("--route", "net-split"),
                         ("--scenario", "net-merge")):
        out = tmp_path / f"{name}{option}.xml"
        assert scene_cli(["build", option, name, "--uavs", "6", "--out", str(out)]) == 0
        assert_same_network(scene.load_scene(out)[0], network(name))
        assert scene_cli(["check", str(out)]) == 0
        lines = capsys.readouterr().out.strip().splitlines()
        net = network(name)
        assert f"{len(net.corridors)} corridors" in lines[0]
        assert "network" in lines[1] and "meshes up to date" in lines[1]
        assert [line.split()[0] for line in lines[-len(net.paths):]] == [
            f"path_{q}" for q in range(len(net.paths))]
    assert scene_cli(["regen", str(out)]) == 0
    assert "network, 5 corridors, 2 origin(s) -> 1 destination(s)" in capsys.readouterr().out


def test_cli_draws_a_random_network_scenario_once_with_its_obstacles(tmp_path):
    preset = scenario("net-train")
    out = tmp_path / "train.xml"
    assert scene_cli(["build", "--scenario", "net-train", "--seed", "3", "--out", str(out)]) == 0
    net, obstacles = scene.load_scene(out)
    spec = preset.route
    assert_same_network(net, make_network(
        spec.corridors, spec.merges, spec.splits, rng=np.random.default_rng(3),
        test=preset.test, sampling=preset.config.corridors))
    assert obstacles.config == preset.config.obstacles
    batch = CorridorBatch(2, preset.num_uavs, scene=out, seed=0)
    batch.reset(seed=0)
    np.testing.assert_array_equal(batch.obstacle_positions[:, :obstacles.config.static],
                                  np.broadcast_to(obstacles.homes, (2, 4, 3)))
    assert set(batch.origins.ravel().tolist()) == {0, 1}


def test_batch_flies_a_network_scene_as_the_layout():
    """Same seed, same actions: the batch built from the committed scene file flies exactly
    as the one built from the layout name."""
    path = ASSETS / "net-diamond.xml"
    batches = [CorridorBatch(3, 6, scene=path, seed=5),
               CorridorBatch(3, 6, route="net-diamond", seed=5)]
    assert_same_network(batches[0].network, batches[1].network)
    for b in batches:
        b.reset(seed=5)
    np.testing.assert_array_equal(batches[0].path_index, batches[1].path_index)
    rng = np.random.default_rng(0)
    for _ in range(40):       # full thrust along the corridor axis, a little noise
        actions = np.clip([1.0, 0.0, 0.5] + rng.normal(0.0, 0.05, (3, 6, 3)), 0.0, 1.0)
        (_, r0, *_), (_, r1, *_) = (b.step(actions) for b in batches)
        np.testing.assert_array_equal(r0, r1)
        np.testing.assert_array_equal(batches[0].positions, batches[1].positions)
        np.testing.assert_array_equal(batches[0].status, batches[1].status)
    assert (batches[0].current_corridor > 0).any()        # past the split, into both branches
    assert {1, 6} <= set(batches[0].current_corridor.ravel().tolist())


def test_committed_network_scene_is_the_layout_with_fresh_meshes():
    net, obstacles = scene.load_scene(ASSETS / "net-diamond.xml")
    assert_same_network(net, network("net-diamond"))
    assert obstacles is None


def test_network_scene_with_obstacles_pins_its_static_ones(tmp_path):
    net = network("net-merge")
    config = ObstacleConfig(static=2, mobile=1)
    state = ObstacleState.empty(1, config)
    draw(state, np.array([0]), packed_corridors(net), np.random.default_rng(3))
    path = scene.save(net, 4, tmp_path / "m.xml", obstacles=from_state(config, state))
    loaded, obstacles = scene.load_scene(path)
    assert isinstance(loaded, Network) and obstacles.config == config
    batch = CorridorBatch(2, 4, scene=path, seed=1)
    batch.reset(seed=1)
    np.testing.assert_array_equal(batch.obstacle_positions[:, :2],
                                  np.broadcast_to(obstacles.homes, (2, 2, 3)))
    assert all(any(c.contains(h) for c in net.corridors) for h in obstacles.homes)


# ------------------------------------------------------------------ bad edits

BAD_EDITS = {
    # a corridor moved: its entry no longer meets the disc it shares with the trunk's exit
    "disc": ("net-diamond", [("corridor_3_anchor", "26.0 15.0 12.0")],
             ["corridor_3: entry disc does not meet disc_3 of corridor_2",
              "'anchor', 'direction', 'length' of corridor_3", "corridor_3_entry_disc"]),
    # the graph edited: corridor 8 said to start where corridor 3 does
    "graph disc": ("net-diamond", [("corridor_8_entry_disc", "3")],
                   ["corridor_8: entry disc does not meet disc_3"]),
    "path": ("net-diamond", [("network_path_1", "0 6 8 9 10 11")],
             ["network_path_1: path [0, 6, 8, 9, 10, 11] is not connected",
              "corridor_6 ends at disc_6, corridor_8 starts at disc_7"]),
    "origin": ("net-merge", [("network_path_1", None)],
               ["origin disc_1 has no path to a destination", "network_origins"]),
    "path gap": ("net-split", [("network_path_0", None)],
                 ["network: field 'path_0' is missing", "renumber"]),
    "disc number": ("net-split", [("corridor_2_exit_disc", "4.5")],
                    ["corridor_2: field 'exit_disc' holds 4.5, which is not a disc number"]),
    "unknown": ("net-split", [], ["network: field 'origin' is unknown"]),  # added below
}


def _bad_scene(tmp_path: Path, case: str) -> tuple[Path, list[str]]:
    layout, edits, expected = BAD_EDITS[case]
    path = scene.save(network(layout), 3, tmp_path / f"{layout}.xml")
    for name, data in edits:
        _set(path, name, data)
    if case == "unknown":
        path.write_text(path.read_text().replace(
            '<numeric name="network_destinations"',
            '<numeric name="network_origin" data="0" />\n    <numeric name="network_destinations"'))
    return path, expected


@pytest.mark.parametrize("case", sorted(BAD_EDITS))
def test_bad_network_edit_is_one_line_and_writes_nothing(tmp_path, case):
    path, expected = _bad_scene(tmp_path, case)
    before = _files(path)
    for attempt in (lambda: scene.load_scene(path), lambda: scene.regen(path),
                    lambda: CorridorBatch(1, 3, scene=path)):
        with pytest.raises(ValueError) as err:
            attempt()
        message = str(err.value)
        assert "\n" not in message and message.startswith(f"{path}: "), message
        for part in expected:
            assert part in message, message
    assert _files(path) == before


def test_cli_check_of_a_bad_network_scene_is_one_error_line(tmp_path, capsys):
    path, expected = _bad_scene(tmp_path, "path")
    before = _files(path)
    for command in ("check", "regen"):
        with pytest.raises(SystemExit) as err:
            cli.run(scene_cli, [command, str(path)])
        assert err.value.code == 2
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"error: {path}: ")
        assert expected[0] in lines[0]
    assert _files(path) == before


def test_cli_build_refuses_test_mode_for_a_layout(tmp_path, capsys):
    with pytest.raises(SystemExit) as err:
        scene_cli(["build", "--route", "net-diamond", "--test", "--out",
                   str(tmp_path / "x.xml")])
    assert err.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "--test" in lines[0]
    assert not (tmp_path / "x.xml").exists()


def test_load_route_refuses_a_network_scene(tmp_path):
    path = scene.save(network("net-split"), 2, tmp_path / "s.xml")
    with pytest.raises(ValueError, match="a corridor network scene .*load_scene"):
        scene.load_route(path)
