"""MJCF scenes: tube meshes on the analytic walls, round trips, hand edits and bad edits,
of corridors and of obstacles."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

import mjcorridor as mjc
from mjcorridor import names, scene
from mjcorridor.batch import ARRIVED, FLYING, CorridorBatch
from mjcorridor.geometry import Cylinder
from mjcorridor.routes import Route, make_route
from mjcorridor.scenarios import scenario
from mjcorridor.scene.__main__ import main as scene_cli

ASSETS = Path(__file__).resolve().parents[1] / "assets" / "scenes"
HAS_PHYSICS = importlib.util.find_spec("mjcorridor.physics") is not None


def _route(spec, seed=0, test=False, difficulty=1.0):
    return make_route(spec, rng=np.random.default_rng(seed), test=test, difficulty=difficulty)


def _set_field(path: Path, k: int, field: str, data: str) -> None:
    """Replace the data of corridor k's custom element `field` in the XML text."""
    name = names.corridor_field(k, field)
    text, count = re.subn(rf'(name="{name}" data=")[^"]*(")', rf"\g<1>{data}\g<2>",
                          path.read_text())
    assert count == 1, f"{name} not found in {path}"
    path.write_text(text)


@pytest.fixture
def cttc_file(tmp_path):
    return scene.save(_route("cttc", test=True), 3, tmp_path / "cttc.xml")


@pytest.mark.parametrize("seed", range(4))
def test_tube_vertices_lie_on_the_analytic_wall(seed):
    route = _route(6, seed=seed, difficulty=0.3 + 0.2 * seed)
    for corridor in route.corridors:
        tube = scene.tube_mesh(corridor)
        v, n = tube.vertices, tube.vertex_normals
        assert np.abs(corridor.wall_distance(v)).max() < 1e-9
        progress = corridor.progress(v)
        assert progress.min() > -1e-9 and progress.max() < 1 + 1e-9
        assert np.isclose(progress.min(), 0) and np.isclose(progress.max(), 1)
        # Normals and face windings point out of the corridor.
        assert np.all(corridor.wall_distance(v + 1e-3 * n) > 0)
        assert np.all(corridor.wall_distance(tube.triangles_center + 1e-3 * tube.face_normals)
                      > corridor.wall_distance(tube.triangles_center))
        assert len(tube.faces) < 5000


def test_built_scene_compiles_with_named_elements_and_discs_on_the_route():
    route = _route("ctctct", seed=3)
    spec = scene.build(route, 7)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    for k, corridor in enumerate(route.corridors):
        geom = model.geom(names.corridor(k))
        assert geom.contype == 0 and geom.conaffinity == 0 and geom.rgba[3] < 1
        assert model.mesh(names.corridor(k)).vertnum == len(scene.tube_mesh(corridor).vertices)
        np.testing.assert_allclose(data.site(names.disc(k)).xpos, corridor.entry_center,
                                   atol=1e-9)
        np.testing.assert_allclose(data.site(names.disc(k)).xmat.reshape(3, 3)[:, 2],
                                   corridor.entry_normal, atol=1e-9)
    np.testing.assert_allclose(data.site(names.disc(len(route))).xpos,
                               route.corridors[-1].exit_center, atol=1e-9)
    for i in range(7):
        body = model.body(names.uav(i))
        assert model.jnt_type[body.jntadr[0]] == mujoco.mjtJoint.mjJNT_FREE
        assert model.geom(names.uav(i)).size[0] == pytest.approx(0.2)
    assert model.ncam >= 2 and {model.cam(c).name for c in range(model.ncam)} >= set(names.CAMERAS)
    for obj, count in ((mujoco.mjtObj.mjOBJ_BODY, model.nbody), (mujoco.mjtObj.mjOBJ_GEOM,
                       model.ngeom), (mujoco.mjtObj.mjOBJ_SITE, model.nsite),
                       (mujoco.mjtObj.mjOBJ_CAMERA, model.ncam), (mujoco.mjtObj.mjOBJ_LIGHT,
                       model.nlight), (mujoco.mjtObj.mjOBJ_MESH, model.nmesh)):
        first = 1 if obj == mujoco.mjtObj.mjOBJ_BODY else 0  # the world body has no name
        assert all(mujoco.mj_id2name(model, obj, j) for j in range(first, count)), obj
    assert model.vis.global_.offwidth >= 1280 and model.vis.global_.offheight >= 720


def test_overview_camera_sees_the_whole_route():
    route = _route(6, seed=5)
    model = scene.build(route, 2).compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    cam = data.cam(names.OVERVIEW_CAMERA)
    points = np.concatenate([c.centerline(np.linspace(0, 1, 20)) for c in route.corridors])
    local = (points - cam.xpos) @ cam.xmat.reshape(3, 3)  # camera frame, looking along -z
    half = np.radians(model.cam(names.OVERVIEW_CAMERA).fovy[0]) / 2
    assert np.all(-local[:, 2] > 0)
    assert np.all(np.abs(local[:, 1] / -local[:, 2]) < np.tan(half))
    assert np.all(np.abs(local[:, 0] / -local[:, 2]) < np.tan(half) * 4 / 3)


def test_round_trip_gives_the_same_geometry(tmp_path):
    route = _route(6, seed=11, difficulty=0.5)
    path = scene.save(route, 4, tmp_path / "six.xml")
    assert sorted(p.name for p in (tmp_path / "six_meshes").iterdir()) == sorted(
        names.mesh_file(k) for k in range(6))
    loaded = scene.load_route(path)
    assert loaded.spec == route.spec
    for a, b in zip(route.corridors, loaded.corridors, strict=True):
        for attr in ("anchor", "rotation", "entry_center", "entry_normal", "exit_center",
                     "exit_normal", "shape_params"):
            va, vb = getattr(a, attr), getattr(b, attr)
            va, vb = (va(), vb()) if callable(va) else (va, vb)
            np.testing.assert_allclose(va, vb, rtol=0, atol=1e-9)
    model = mujoco.MjModel.from_xml_path(str(path))
    assert model.nmesh == 6 and model.nbody == 4 + 2
    assert scene.scene_uavs(path) == 4


def test_edited_number_changes_the_loaded_geometry_after_regen(tmp_path, capsys):
    path = scene.save(_route("c", test=True), 2, tmp_path / "lane.xml")
    _set_field(path, 0, "length", "12")
    with pytest.raises(ValueError, match=r"corridor_0 is stale.*mjcorridor\.scene regen"):
        scene.load_route(path)
    assert scene_cli(["check", str(path)]) == 1
    assert scene_cli(["regen", str(path)]) == 0
    lane = scene.load_route(path).corridors[0]
    assert isinstance(lane, Cylinder) and lane.length == 12.0
    np.testing.assert_allclose(lane.entry_center, [4.0, 0.0, 12.0], atol=1e-12)
    np.testing.assert_allclose(lane.exit_center, [16.0, 0.0, 12.0], atol=1e-12)
    assert scene.scene_uavs(path) == 2
    model = mujoco.MjModel.from_xml_path(str(path))
    assert model.mesh_vertnum[0] == len(scene.tube_mesh(lane).vertices)


def test_missing_mesh_file_is_refused_with_the_regen_hint(cttc_file):
    (cttc_file.parent / "cttc_meshes" / names.mesh_file(2)).unlink()
    with pytest.raises(ValueError, match=r"corridor_2 is missing.*regen"):
        scene.load_route(cttc_file)


BAD_EDITS = [
    (3, "anchor", "39.0 -4.94 26.08", "corridor_3", "anchor"),  # disconnected
    (0, "radius", "0.15", "corridor_0", "radius"),  # inside the UAV radius
    (1, "radius", "7", "corridor_1", "radius"),  # R <= r
    (0, "length", "0", "corridor_0", "length"),
    (3, "length", "-4", "corridor_3", "length"),
    (2, "type", "cone", "corridor_2", "type"),
    (1, "axis", "0 1", "corridor_1", "axis"),  # wrong count
    (0, "radius", "two", "corridor_0", "radius"),  # non-numeric
    (2, "end", "nan 0 0", "corridor_2", "end"),
]


@pytest.mark.parametrize(("k", "field", "data", "corridor", "named"), BAD_EDITS)
def test_bad_edit_names_the_corridor_and_the_field(cttc_file, k, field, data, corridor, named):
    _set_field(cttc_file, k, field, data)
    with pytest.raises(ValueError) as err:
        scene.load_route(cttc_file)
    message = str(err.value)
    assert "\n" not in message and corridor in message and f"'{named}'" in message, message


def test_cli_build_and_check_print_the_route(tmp_path, capsys):
    out = tmp_path / "r.xml"
    assert scene_cli(["build", "--route", "ctc", "--seed", "2", "--uavs", "3", "--out",
                      str(out)]) == 0
    assert scene_cli(["check", str(out)]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert "meshes up to date" in lines[1]
    assert [line.split()[:2] for line in lines[2:]] == [
        ["corridor_0", "cylinder"], ["corridor_1", "torus"], ["corridor_2", "cylinder"]]


def _fly_straight(batch, steps=60):
    """Full thrust along each UAV's current corridor axis (theta = 0 is +z standard)."""
    batch.reset(seed=0)
    for _ in range(steps):
        _, _, _, _, info = batch.step(np.tile([1.0, 0.0, 0.5], (1, batch.num_uavs, 1)))
        if not (batch.status == FLYING).any():
            break
    return batch


@pytest.mark.parametrize("mode", ["kinematic", pytest.param("physics", marks=pytest.mark.skipif(
    not HAS_PHYSICS, reason="mjcorridor.physics is not written yet"))])
def test_corridor_batch_runs_on_an_edited_scene(tmp_path, mode):
    path = scene.save(_route("c", test=True), 3, tmp_path / "lane.xml")
    _set_field(path, 0, "anchor", "10.0 5.0 12.0")
    scene.regen(path)
    batch = CorridorBatch(num_worlds=1, num_uavs=3, scene=path, mode=mode, seed=0)
    batch.reset(seed=0)
    lane = batch.routes[0].corridors[0]
    np.testing.assert_allclose(lane.anchor, [10.0, 5.0, 12.0])
    assert np.all(lane.contains(batch.positions[0]))
    _fly_straight(batch)
    assert np.all(batch.status == ARRIVED)


BUILT_BY = {   # assets/README.md: how each committed scene was made
    "cttc": ["--route", "cttc", "--seed", "0", "--test"],
    "six": ["--route", "6", "--seed", "6", "--test"],
    "htransrl-l20": ["--scenario", "htransrl-l20", "--seed", "0"],
    "net-diamond": ["--scenario", "net-diamond", "--uavs", "12"],
}


@pytest.mark.parametrize("name", sorted(BUILT_BY))
def test_committed_example_scenes_are_what_their_build_commands_write(name, tmp_path, capsys):
    out = tmp_path / f"{name}.xml"
    scene_cli(["build", *BUILT_BY[name], "--out", str(out)])
    assert out.read_text() == (ASSETS / f"{name}.xml").read_text()
    meshes = sorted((tmp_path / f"{name}_meshes").iterdir())
    assert [m.name for m in meshes] == sorted(
        m.name for m in (ASSETS / f"{name}_meshes").iterdir())
    for mesh in meshes:
        assert mesh.read_bytes() == (ASSETS / f"{name}_meshes" / mesh.name).read_bytes()


def test_committed_example_scenes_load():
    cttc = scene.load_route(ASSETS / "cttc.xml")
    assert cttc.spec == "cttc"
    assert [c.shape_params()[1] for c in cttc.corridors if c.letter == "c"] == [20.0, 20.0]
    assert all(abs(c.mu) < 1e-12 for c in cttc.corridors if c.letter == "t")
    assert len(scene.load_route(ASSETS / "six.xml")) == 6


# ------------------------------------------------------------------ obstacles


def _set_numeric(path: Path, name: str, data: str | None) -> None:
    """Set the data of custom numeric `name` (None: delete the element)."""
    pattern = rf'\s*<numeric name="{name}" data="[^"]*" />' if data is None else (
        rf'(<numeric name="{name}" data=")[^"]*(")')
    text, count = re.subn(pattern, "" if data is None else rf"\g<1>{data}\g<2>",
                          path.read_text())
    assert count == 1, f"{name} not found in {path}"
    path.write_text(text)


@pytest.fixture
def l20_file(tmp_path):
    out = tmp_path / "l20.xml"
    assert scene_cli(["build", "--scenario", "htransrl-l20", "--seed", "3", "--uavs", "4",
                      "--out", str(out)]) == 0
    return out


def test_scenario_scene_round_trip_keeps_route_and_obstacles(l20_file, capsys):
    preset = scenario("htransrl-l20")
    route, obstacles = scene.load_scene(l20_file)
    assert route.spec == preset.route and obstacles.config == preset.config.obstacles
    assert obstacles.homes.shape == (4, 3) and len(set(obstacles.corridors.tolist())) == 4
    for home, k in zip(obstacles.homes, obstacles.corridors, strict=True):
        assert route.corridors[k].contains(home)
    # the file shows every obstacle: static ones at their homes, grey; mobile ones red
    model = mujoco.MjModel.from_xml_path(str(l20_file))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    for j in range(7):
        body, geom = model.body(names.obstacle(j)), model.geom(names.obstacle(j))
        assert body.mocapid[0] >= 0 and geom.contype == 0 and geom.conaffinity == 0
        red = geom.rgba[0] > 2 * geom.rgba[1]
        assert red == (j >= 4)
        if j < 4:
            np.testing.assert_allclose(data.xpos[body.id], obstacles.homes[j], atol=1e-4)
    capsys.readouterr()
    assert scene_cli(["check", str(l20_file)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "4 static + 3 mobile obstacles, meshes up to date" in lines[0]
    assert [line.split()[:2] for line in lines[-5:]] == [["obstacles", "settings"]] + [
        [names.obstacle(j), "static"] for j in range(4)]
    # regen keeps them, exactly
    before = scene.read_obstacles(l20_file, route)
    assert scene_cli(["regen", str(l20_file)]) == 0
    after = scene.load_scene(l20_file)[1]
    assert after.config == before.config
    np.testing.assert_array_equal(after.homes, before.homes)
    assert scene.scene_uavs(l20_file) == 4


@pytest.mark.parametrize("mode", ["kinematic", pytest.param("physics", marks=pytest.mark.skipif(
    not HAS_PHYSICS, reason="mjcorridor.physics is not written yet"))])
def test_batch_on_a_scene_with_obstacles_brings_them_back(l20_file, mode):
    _, obstacles = scene.load_scene(l20_file)
    batch = CorridorBatch(num_worlds=3, num_uavs=4, scene=l20_file, mode=mode, seed=1)
    assert batch.config.obstacles == obstacles.config and batch.config.observation.token_types
    batch.reset(seed=2)
    np.testing.assert_array_equal(batch.obstacle_kinds, [0, 0, 0, 0, 1, 1, 1])
    for w in range(3):
        np.testing.assert_array_equal(batch.obstacle_positions[w, :4], obstacles.homes)
    mobile = batch.obstacle_positions[:, 4:].copy()
    assert not np.allclose(mobile[0], mobile[1])              # drawn per episode
    for _ in range(3):
        batch.step(np.full((3, 4, 3), 0.5))
    jitter = np.abs(batch.obstacle_positions[:, :4] - obstacles.homes).max()
    assert 0 < jitter < 10 * obstacles.config.jitter
    batch.reset(seed=5)
    np.testing.assert_array_equal(batch.obstacle_positions[1, :4], obstacles.homes)


def test_edited_obstacle_moves_and_scene_obstacles_replace_the_configs(l20_file):
    route, obstacles = scene.load_scene(l20_file)
    inner = route.corridors[obstacles.corridors[1]].centerline(np.array([0.5]))[0]
    _set_numeric(l20_file, names.obstacle_field(1, "home"), " ".join(map(str, inner.tolist())))
    _set_numeric(l20_file, names.obstacles_field("mobile"), "1")
    _set_numeric(l20_file, names.obstacle_field(3, "home"), None)       # three static left
    _, edited = scene.load_scene(l20_file)
    assert edited.config.static == 3 and edited.config.mobile == 1
    np.testing.assert_array_equal(edited.homes[1], inner)
    config = mjc.EnvConfig(obstacles=mjc.ObstacleConfig(static=9, radius=1.0))
    batch = CorridorBatch(num_worlds=1, num_uavs=2, scene=l20_file, config=config, seed=0)
    assert batch.config.obstacles == edited.config
    batch.reset()
    np.testing.assert_array_equal(batch.obstacle_positions[0, 1], inner)
    assert scene_cli(["regen", str(l20_file)]) == 0
    model = mujoco.MjModel.from_xml_path(str(l20_file))
    assert model.nmocap == 1 + 4
    np.testing.assert_allclose(model.body(names.obstacle(1)).pos, inner, atol=1e-4)


def test_scene_without_obstacles_keeps_the_configs_obstacles(cttc_file):
    assert scene.load_scene(cttc_file)[1] is None
    config = mjc.EnvConfig(obstacles=mjc.ObstacleConfig(static=2, mobile=1))
    batch = CorridorBatch(num_worlds=2, num_uavs=3, scene=cttc_file, config=config, seed=0)
    batch.reset()
    assert batch.config.obstacles == config.obstacles
    assert not np.allclose(batch.obstacle_positions[0, :2], batch.obstacle_positions[1, :2])


BAD_OBSTACLE_EDITS = [
    (names.obstacle_field(2, "home"), "500 500 500", "obstacle_2", "home", "outside every"),
    ("first entry", "", "obstacle_0", "home", "clearance"),
    (names.obstacle_field(1, "home"), "1 2", "obstacle_1", "home", "needs 3"),
    (names.obstacle_field(0, "home"), "a b c", "obstacle_0", "home", "not numeric"),
    (names.obstacle_field(3, "home"), "1 inf 2", "obstacle_3", "home", "finite"),
    (names.obstacle_field(1, "home"), None, "obstacle_1", "home", "missing"),
    (names.obstacles_field("mobile"), "-1", "obstacles", "mobile", "non-negative integer"),
    (names.obstacles_field("mobile"), "1.5", "obstacles", "mobile", "integer"),
    (names.obstacles_field("radius"), "-0.5", "obstacles", "radius", "non-negative"),
    (names.obstacles_field("speed_min"), "3", "obstacles", "speed_min", "speed_max"),
    (names.obstacles_field("jitter"), "small", "obstacles", "jitter", "not numeric"),
    ("obstacles_speed", "1", "obstacles", "speed", "unknown"),
    ("obstacle_0_pos", "1 2 3", "obstacle_0", "pos", "unknown"),
]


@pytest.mark.parametrize(("name", "data", "obstacle", "field", "words"), BAD_OBSTACLE_EDITS)
def test_bad_obstacle_edit_names_the_obstacle_and_the_field(l20_file, name, data, obstacle,
                                                            field, words):
    route = scene.load_route(l20_file)
    if name == "first entry":            # a home 1.0 along the first lane: in the spawn area
        lane = route.corridors[0]
        name, data = names.obstacle_field(0, "home"), " ".join(
            map(str, (lane.entry_center + 1.0 * lane.direction).tolist()))
    if name in ("obstacles_speed", "obstacle_0_pos"):          # a new (misspelt) element
        text = l20_file.read_text()
        l20_file.write_text(text.replace("</custom>",
                                         f'<numeric name="{name}" data="{data}" /></custom>'))
    else:
        _set_numeric(l20_file, name, data)
    text = l20_file.read_text()
    meshes = {p.name: p.read_bytes() for p in (l20_file.parent / "l20_meshes").iterdir()}
    for attempt in (lambda: scene.load_scene(l20_file), lambda: scene.regen(l20_file),
                    lambda: CorridorBatch(num_worlds=1, num_uavs=2, scene=l20_file)):
        with pytest.raises(ValueError) as err:
            attempt()
        message = str(err.value)
        assert "\n" not in message and message.startswith(str(l20_file)), message
        assert f"{obstacle}:" in message and f"'{field}'" in message and words in message, \
            message
    assert l20_file.read_text() == text                          # nothing was rewritten
    assert {p.name: p.read_bytes() for p in (l20_file.parent / "l20_meshes").iterdir()} == meshes
    with pytest.raises(ValueError, match=obstacle):
        scene_cli(["check", str(l20_file)])


def test_cli_build_refuses_a_scenario_with_a_route_or_test(tmp_path, capsys):
    for extra in (["--route", "ctc"], ["--test"]):
        with pytest.raises(SystemExit) as err:
            scene_cli(["build", "--scenario", "htransrl-l20", *extra, "--out",
                       str(tmp_path / "x.xml")])
        assert err.value.code == 2
    assert not (tmp_path / "x.xml").exists()


def test_committed_scenario_scene_loads():
    route, obstacles = scene.load_scene(ASSETS / "htransrl-l20.xml")
    assert route.spec == "cttcttc" and obstacles.config == scenario("htransrl-l20").config.obstacles


# ------------------------------------------------------------------ quadrotor scenes


def _is_quadrotor_scene(path: Path) -> bool:
    """The compiled file draws UAV 0 as a quadrotor: a box core on its free body with four
    arms and four rotor discs that collide with nothing."""
    m = mujoco.MjModel.from_xml_path(str(path))
    core = m.geom(names.uav(0))
    if core.type[0] != mujoco.mjtGeom.mjGEOM_BOX:
        assert core.type[0] == mujoco.mjtGeom.mjGEOM_SPHERE
        return False
    parts = [m.geom(f"{names.uav(0)}_{p}_{k}") for p in ("arm", "rotor") for k in range(4)]
    assert all(p.bodyid == core.bodyid and p.contype == p.conaffinity == 0 for p in parts)
    assert all(p.type[0] == mujoco.mjtGeom.mjGEOM_CYLINDER for p in parts[4:])
    return True


def test_cli_build_body_quadrotor_writes_quadrotors_that_regen_keeps(tmp_path, capsys):
    out = tmp_path / "quad.xml"
    assert scene_cli(["build", "--route", "c", "--test", "--uavs", "3", "--body", "quadrotor",
                      "--out", str(out)]) == 0
    assert "3 quadrotor UAVs" in capsys.readouterr().out
    assert scene.read_body(out) == "quadrotor" and _is_quadrotor_scene(out)
    assert scene_cli(["check", str(out)]) == 0
    assert "3 quadrotor UAVs, meshes up to date" in capsys.readouterr().out
    _set_field(out, 0, "length", "26.0")        # an edit, then regen: still quadrotors
    assert scene_cli(["regen", str(out)]) == 0
    assert "quadrotor UAVs" in capsys.readouterr().out
    assert scene.read_body(out) == "quadrotor" and _is_quadrotor_scene(out)
    assert scene.load_route(out).corridors[0].length == 26.0
    scene.regen(out, mjc.EnvConfig())            # the file's body wins over the config's
    assert _is_quadrotor_scene(out)
    plain = tmp_path / "plain.xml"
    assert scene_cli(["build", "--route", "ct", "--out", str(plain)]) == 0
    assert scene.read_body(plain) == "point" and not _is_quadrotor_scene(plain)


def test_editing_the_body_and_regen_switches_it(cttc_file):
    assert scene.read_body(cttc_file) == "point"
    text = cttc_file.read_text()
    cttc_file.write_text(text.replace('name="uavs_body" data="point"',
                                      'name="uavs_body" data="quadrotor"'))
    scene.regen(cttc_file)
    assert _is_quadrotor_scene(cttc_file) and scene.scene_uavs(cttc_file) == 3
    assert scene.load_route(cttc_file).spec == "cttc"


def test_scene_without_a_body_element_draws_points(cttc_file):
    cttc_file.write_text(re.sub(r'\s*<text name="uavs_body" data="point" />', "",
                                cttc_file.read_text()))
    assert 'name="uavs_body"' not in cttc_file.read_text()
    assert scene.read_body(cttc_file) == "point"
    scene.regen(cttc_file)
    assert scene.read_body(cttc_file) == "point" and not _is_quadrotor_scene(cttc_file)


def test_unknown_body_is_one_line_error(tmp_path, cttc_file, capsys):
    with pytest.raises(SystemExit) as err:
        scene_cli(["build", "--body", "hexacopter", "--out", str(tmp_path / "x.xml")])
    assert err.value.code == 2
    message = capsys.readouterr().err.strip()
    assert "\n" not in message and "--body" in message and "'hexacopter'" in message
    assert not (tmp_path / "x.xml").exists()
    cttc_file.write_text(cttc_file.read_text().replace('data="point"', 'data="hexacopter"'))
    before = cttc_file.read_text()
    for call in (scene.read_body, scene.regen):
        with pytest.raises(ValueError) as err:
            call(cttc_file)
        message = str(err.value)
        assert "\n" not in message and "uavs_body" in message and "'hexacopter'" in message
        assert str(cttc_file) in message
    assert cttc_file.read_text() == before           # nothing written


MESH_DAMAGE = {
    "garbage body": lambda header, body: header + b"\nthis is not an OBJ file\n",
    "a moved vertex": lambda header, body: header + body.replace(b"v ", b"v 9", 1),
    "a lost triangle": lambda header, body: header + body[:body.rindex(b"\nf ")] + b"\n",
    "not UTF-8": lambda header, body: header + b"\nv \xff\xfe 0 0\n" + body,
}


@pytest.mark.parametrize("damage", sorted(MESH_DAMAGE))
def test_a_mesh_damaged_below_its_intact_header_is_refused_in_one_line(cttc_file, capsys,
                                                                       damage):
    mesh = cttc_file.parent / "cttc_meshes" / names.mesh_file(1)
    header, body = mesh.read_bytes().split(b"\n", 1)
    mesh.write_bytes(MESH_DAMAGE[damage](header, body))
    with pytest.raises(ValueError) as err:
        scene.load_route(cttc_file)
    message = str(err.value)
    assert "\n" not in message and "corridor_1 is damaged" in message and "regen" in message
    assert scene_cli(["check", str(cttc_file)]) == 1
    out, errors = capsys.readouterr()
    assert "meshes STALE or DAMAGED" in out and "corridor_1 is damaged" in errors
    assert scene_cli(["regen", str(cttc_file)]) == 0
    scene.load_route(cttc_file)
    assert mujoco.MjModel.from_xml_path(str(cttc_file)).nmesh == 4


def test_check_into_a_closed_pipe_exits_quietly(cttc_file):
    """`check FILE | head -1`: the reader is gone before the output is written."""
    import subprocess
    import sys

    child = subprocess.Popen([sys.executable, "-m", "mjcorridor.scene", "check",
                              str(cttc_file)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             cwd=Path(__file__).resolve().parents[1])
    child.stdout.close()
    errors = child.stderr.read().decode()
    assert child.wait() == 141 and errors == "", errors


def test_a_mesh_stays_up_to_date_where_reading_rounds_otherwise(cttc_file):
    """The mesh header hashes the parameters' text in the scene file, not the numbers read
    from it: another CPU normalises the directions read from the file with other last bits
    (seen with OPENBLAS_CORETYPE=Prescott), and its meshes must still be up to date; a
    number spelt otherwise is the same number, an edited one is stale."""
    route = scene.read_route(cttc_file)
    nudged = Route([Cylinder(np.nextafter(c.anchor, np.inf), c.direction, c.radius, c.length)
                    if isinstance(c, Cylinder) else c for c in route.corridors])
    assert any(not np.array_equal(a.anchor, b.anchor)
               for a, b in zip(route.corridors, nudged.corridors, strict=True))
    assert scene.stale_meshes(cttc_file, nudged) == []
    text = cttc_file.read_text()
    field = 'name="corridor_0_length" data="'
    start = text.index(field) + len(field)
    value = text[start:text.index('"', start)]
    cttc_file.write_text(text.replace(field + value, field + value + "0", 1))  # same number
    assert scene.stale_meshes(cttc_file, route) == []
    cttc_file.write_text(text.replace(field + value, field + value + "1", 1))
    assert scene.stale_meshes(cttc_file, route) == [
        f"{cttc_file}: mesh of corridor_0 is stale (its parameters were edited after the mesh "
        f"was made): run `python -m mjcorridor.scene regen {cttc_file}`"]
