"""Rendering corridor networks: every corridor's tube in a frame, UAVs coloured by their
destination (or path, or status), ended ones greyed, recordings and the env on a network,
render_rollout on net-merge, and human mode's window on a network."""

from __future__ import annotations

import imageio.v2 as imageio
import numpy as np
import pytest
from test_viewer import _child, xvfb  # noqa: F401 (xvfb: the X server fixture)

import mjcorridor as mjc
from mjcorridor import ARRIVED, COLLIDED, FLYING, STATUS_NAMES, TIMEOUT, WAITING, names
from mjcorridor.evaluation.render_rollout import main as render_rollout
from mjcorridor.networks import network
from mjcorridor.policies import ScriptedPolicy
from mjcorridor.render import (
    COLOR_BY,
    DESTINATION_NAMES,
    DESTINATION_RGBA,
    STATUS_RGBA,
    FrameRenderer,
    ended_rgba,
    legend,
    path_legend,
    recorded_frame,
    rollout,
    uav_colors,
)

LAYOUTS = ("net-merge", "net-split", "net-diamond")


def _project(renderer, points) -> np.ndarray:
    """(P, 2) (column, row) where the renderer's camera sees world points (pinhole)."""
    m, d = renderer.model, renderer.data
    cam = m.camera(renderer.camera).id
    local = (np.asarray(points, dtype=float) - d.cam_xpos[cam]) @ d.cam_xmat[cam].reshape(3, 3)
    focal = 0.5 * renderer.height / np.tan(np.radians(m.cam_fovy[cam]) / 2)
    return np.stack([0.5 * renderer.width + focal * local[:, 0] / -local[:, 2],
                     0.5 * renderer.height - focal * local[:, 1] / -local[:, 2]], axis=1)


def _nearest(pixel: np.ndarray, palette: dict) -> object:
    """The palette key whose rgb, scaled to a maximum of 1, is nearest the pixel's."""
    seen = pixel / max(pixel.max(), 1)
    return min(palette, key=lambda k: np.linalg.norm(np.array(palette[k][:3])
                                                     / max(palette[k][:3]) - seen))


# ------------------------------------------------------------------ colours (no GL)


def test_uav_colors_match_a_plain_loop():
    rng = np.random.default_rng(0)
    status = rng.integers(0, len(STATUS_NAMES), 200)
    destinations, paths = rng.integers(0, 11, 200), rng.integers(0, 5, 200)
    for color_by in COLOR_BY:
        got = uav_colors(status, color_by, destinations, paths)
        for i, s in enumerate(status):
            if color_by == "status":
                want = np.array(STATUS_RGBA[int(s)])
            else:
                key = destinations[i] if color_by == "destination" else paths[i]
                want = np.array(DESTINATION_RGBA[key % len(DESTINATION_RGBA)], dtype=float)
                if s not in (FLYING, WAITING):
                    want[:3] = 0.3 * want[:3] + 0.7 * 0.5
                if s == WAITING:
                    want[3] = 0.0
            np.testing.assert_allclose(got[i], want, atol=1e-12, err_msg=f"{color_by} {i}")
    assert len(set(DESTINATION_RGBA)) == len(DESTINATION_RGBA) == len(DESTINATION_NAMES)
    assert uav_colors(status).shape == (200, 4)      # a route: one destination, by status
    np.testing.assert_array_equal(uav_colors(status, "destination")[status == FLYING, :3],
                                  np.tile(DESTINATION_RGBA[0][:3], ((status == FLYING).sum(), 1)))


def test_bad_colour_arguments_are_refused():
    status = np.zeros(3, dtype=np.int8)
    for bad, named in ((dict(color_by="speed"), "color_by"),
                       (dict(color_by="destination", destinations=np.zeros(2, int)),
                        "destinations"),
                       (dict(color_by="destination", destinations=np.full(3, 0.5)),
                        "destinations"),
                       (dict(color_by="path", paths=np.array([0, -1, 0])), "path_index")):
        with pytest.raises(ValueError, match=named) as err:
            uav_colors(status, **bad)
        assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match="color_by"):
        FrameRenderer(network("net-merge"), 2, color_by="rainbow")
    with pytest.raises(ValueError, match="color_by"):
        mjc.parallel_env(route="net-merge", render_mode="rgb_array", color_by="rainbow")


def test_legends_name_each_destination_and_path_with_its_colour():
    split = network("net-split")
    assert legend(split) == ["destination 0 (disc_4): orange", "destination 1 (disc_5): magenta"]
    assert path_legend(split) == ["path 0 (corridors 0, 1, 2): orange",
                                  "path 1 (corridors 0, 3, 4): magenta"]


# ------------------------------------------------------------------ frames


def _scene_frames(name: str):
    """Overview frames (640x480) of a layout with its UAVs hidden: as drawn, and with each
    corridor's tube left out in turn; and each corridor's centreline midpoint in pixels."""
    net = network(name)
    n = 2
    status = np.full(n, WAITING)
    with FrameRenderer(net, n, None, 640, 480) as renderer:
        assert renderer.color_by == "destination"
        drawn = renderer.frame(np.zeros((n, 3)), status).astype(int)
        tubes = [renderer.model.geom(names.corridor(k)).id for k in range(len(net.corridors))]
        assert renderer.model.ngeom >= len(tubes)
        middle = _project(renderer, [c.centerline(np.array([0.5]))[0] for c in net.corridors])
        without = []
        for geom in tubes:
            alpha = renderer.model.geom_rgba[geom, 3]
            renderer.model.geom_rgba[geom, 3] = 0.0
            without.append(renderer.frame(np.zeros((n, 3)), status).astype(int))
            renderer.model.geom_rgba[geom, 3] = alpha
    return net, drawn, without, middle


@pytest.mark.gl
@pytest.mark.parametrize("name", LAYOUTS)
def test_a_network_frame_shows_the_tube_of_every_corridor(name):
    net, drawn, without, middle = _scene_frames(name)
    for k, (col, row) in enumerate(middle):
        assert 0 <= col < 640 and 0 <= row < 480, (k, col, row)   # the overview sees it all
        r, c = int(round(row)), int(round(col))
        patch = np.abs(drawn[r - 2:r + 3, c - 2:c + 3] - without[k][r - 2:r + 3, c - 2:c + 3])
        assert patch.sum(axis=-1).min() > 15, (name, k)       # its tube tints its middle
    assert net.num_discs and len(without) == len(net.corridors)


def _colour_pixel(net_name: str, status: int, destination: int, color_by=None) -> np.ndarray:
    """Centre pixel of a tracking view of one UAV 5 above a network's first lane (no tube
    tints it) with the given status and destination."""
    net = network(net_name)
    above = net.corridors[0].centerline(np.array([0.5])) + [0.0, 0.0, 5.0]
    with FrameRenderer(net, 1, None, 320, 240, "tracking", color_by) as renderer:
        frame = renderer.frame(above, np.array([status]), destinations=np.array([destination]))
    return frame[120, 160].astype(int)


@pytest.mark.gl
def test_each_destination_is_drawn_in_its_own_colour_and_ended_uavs_greyed():
    palette = dict(enumerate(DESTINATION_RGBA))
    for d in palette:
        assert _nearest(_colour_pixel("net-split", FLYING, d), palette) == d, d
    for d in (0, 1):
        flying = _colour_pixel("net-split", FLYING, d)
        for status in (ARRIVED, COLLIDED):
            ended = _colour_pixel("net-split", status, d)
            spread = (ended.max() - ended.min()) / (flying.max() - flying.min())
            assert spread < 0.5, (d, status, flying, ended)              # greyed
            assert _nearest(ended, {k: ended_rgba(np.array(v)) for k, v in palette.items()}
                            ) == d, (d, status, ended)


@pytest.mark.gl
def test_the_status_option_gives_the_status_colours_on_a_network():
    palette = {s: c for s, c in STATUS_RGBA.items() if s != WAITING}
    for status in (FLYING, ARRIVED, COLLIDED, TIMEOUT):
        pixel = _colour_pixel("net-split", status, 1, "status")
        assert _nearest(pixel, palette) == status, (status, pixel)


@pytest.mark.gl
@pytest.mark.parametrize("camera", names.CAMERAS)
def test_uavs_of_a_split_are_drawn_in_their_destinations_colours_where_they_fly(camera):
    """net-split, scripted policy, 12 UAVs, step 26 (past the split, in the tori and lanes):
    at each flying UAV's projected centre the frame is what it is with every UAV given
    that UAV's destination, and not what it is with every UAV given the other one (UAVs
    within 8 px of another one's projection, or out of view, are skipped). The tubes tint
    the UAVs inside them; the palette itself is checked above a lane (previous tests)."""
    batch = mjc.CorridorBatch(1, 12, route="net-split", seed=0)
    recording = rollout(batch, ScriptedPolicy(batch.config), seed=0, max_steps=26)
    destinations = recording.destinations
    np.testing.assert_array_equal(destinations, batch.destinations[0])
    np.testing.assert_array_equal(recording.paths, batch.path_index[0])
    assert recording.route is batch.network and set(destinations) == {0, 1}
    t = 26
    with FrameRenderer(recording.route, 12, batch.config, 1280, 720, camera) as renderer:
        frame = recorded_frame(recording, renderer, t).astype(int)
        pixels = _project(renderer, recording.positions[t])
        every = [renderer.frame(recording.positions[t], recording.status[t],
                                destinations=np.full(12, d)).astype(int) for d in (0, 1)]
    flying = recording.status[t] == FLYING
    apart = np.array([np.sort(np.linalg.norm(pixels - p, axis=1))[1] > 8 for p in pixels])
    seen = (pixels > 0).all(axis=1) & (pixels < (1280, 720)).all(axis=1)
    checked = np.flatnonzero(flying & apart & seen)
    assert len(checked) >= 4 and set(destinations[checked]) == {0, 1}, checked
    for i in checked:
        col, row = np.round(pixels[i]).astype(int)
        own, other = (every[d][row, col] for d in (destinations[i], 1 - destinations[i]))
        near, far = np.abs(frame[row, col] - own).sum(), np.abs(frame[row, col] - other).sum()
        assert far > 60 and near < 0.3 * far, (i, frame[row, col], own, other)


@pytest.mark.gl
def test_recording_and_frames_on_a_network_keep_routes_unchanged():
    """A route's recording holds all-zero destinations and paths and draws by status."""
    batch = mjc.CorridorBatch(1, 3, route="cttc", seed=1, test=True)
    recording = rollout(batch, ScriptedPolicy(batch.config), seed=1, max_steps=3)
    assert recording.route is batch.routes[0]
    np.testing.assert_array_equal(recording.destinations, np.zeros(3))
    np.testing.assert_array_equal(recording.paths, np.zeros(3))
    with FrameRenderer(recording.route, 3, batch.config, 64, 48) as renderer:
        recorded_frame(recording, renderer, 3)
        assert renderer.color_by == "status"
        np.testing.assert_allclose(renderer.model.geom_rgba[renderer._geoms],
                                   [STATUS_RGBA[int(s)] for s in recording.status[3]], atol=1e-7)


@pytest.mark.gl
def test_random_networks_are_recorded_and_drawn_per_episode():
    """A batch of random networks (a new one each reset): the recording holds the world's
    network and the env's renderer rebuilds its scene for each episode's network."""
    spec = mjc.RandomNetworks(6, merges=1, splits=1)
    batch = mjc.CorridorBatch(1, 4, route=spec, seed=0)
    recording = rollout(batch, ScriptedPolicy(batch.config), seed=0, max_steps=3)
    assert recording.route is batch.networks[0]
    with FrameRenderer(recording.route, 4, batch.config, 64, 48) as renderer:
        recorded_frame(recording, renderer, 3)
        assert all(renderer.model.geom(names.corridor(k)) for k in range(6))
    env = mjc.parallel_env(route=spec, num_uavs=4, seed=0, render_mode="rgb_array",
                           render_size=(64, 48))
    shown = []
    for seed in (0, 1):
        env.reset(seed=seed)
        env.render()
        assert env._renderer.route is env.batch.networks[0]
        shown.append(env._renderer.model)
    assert shown[0] is not shown[1]
    env.close()


# ------------------------------------------------------------------ env and CLI


@pytest.mark.gl
def test_env_renders_a_network_by_destination_or_by_status():
    for color_by, expected in ((None, "destination"), ("status", "status")):
        env = mjc.parallel_env(route="net-merge", num_uavs=12, seed=0, render_mode="rgb_array",
                               render_size=(160, 120), color_by=color_by)
        env.reset(seed=0)
        first = env.render()
        for _ in range(5):
            env.step({a: np.array([1.0, 0.5, 0.5]) for a in env.agents})
        last = env.render()
        assert first.shape == last.shape == (120, 160, 3) and np.abs(
            last.astype(int) - first).max() > 30
        renderer = env._renderer
        assert renderer.color_by == expected and renderer.route is env.batch.network
        want = uav_colors(env.batch.status[0], expected, env.batch.destinations[0],
                          env.batch.path_index[0])
        np.testing.assert_allclose(renderer.model.geom_rgba[renderer._geoms], want, atol=1e-7)
        env.close()


@pytest.mark.gl
def test_render_rollout_on_net_merge_writes_an_mp4_and_tracks_the_uavs(tmp_path, capsys):
    out = tmp_path / "merge.mp4"
    result = render_rollout(["--route", "net-merge", "--uavs", "12", "--policy", "scripted",
                             "--size", "160x120", "--max-steps", "20", "--camera", "tracking",
                             "--color-by", "path", "--out", str(out), "--quiet"])
    recording = result.recording
    assert result.frames == recording.steps + 1 == 21
    with imageio.get_reader(str(out)) as reader:
        frames = [f for f in reader]
    assert len(frames) == 21 and frames[0].shape == (120, 160, 3)
    printed = capsys.readouterr().out
    assert ("network 'net-merge' (5 corridors, 2 origins, 1 destination, 2 paths)" in printed
            and "UAVs coloured by path (ended ones greyed): path 0 (corridors 0, 1, 4): orange; "
            "path 1 (corridors 2, 3, 4): magenta" in printed)
    rows = {line.split()[0]: line.split()[1:] for line in printed.splitlines()
            if line.startswith("uav_")}
    for i in range(12):
        assert rows[names.uav(i)][-2:] == [str(recording.paths[i]),
                                           str(recording.destinations[i])]
    with FrameRenderer(recording.route, 12, None, 160, 120, "tracking") as renderer:
        cam = renderer.model.camera(names.TRACKING_CAMERA).id
        offsets = []
        for t in (0, 10, 20):
            recorded_frame(recording, renderer, t)
            flying = recording.status[t] == FLYING
            offsets.append(renderer.data.cam_xpos[cam] - recording.positions[t][flying].mean(0))
        pixels = _project(renderer, recording.positions[20][flying])   # both lanes in view
    np.testing.assert_allclose(offsets, np.tile(offsets[0], (3, 1)), atol=1e-9)
    assert flying.sum() >= 6 and len(set(recording.paths[flying])) == 2
    assert ((pixels > 0) & (pixels < (160, 120))).all(), pixels
    with pytest.raises(SystemExit) as err:
        render_rollout(["--route", "net-nowhere", "--out", str(out)])
    assert err.value.code == 2 and "net-merge, net-split, net-diamond" in capsys.readouterr().err


HUMAN_NETWORK = """
import json, time
import numpy as np
import mjcorridor as mjc
from mjcorridor.render import uav_colors
env = mjc.parallel_env(route="net-split", num_uavs=6, seed=0, render_mode="human")
env.reset(seed=0)
for _ in range(3):
    env.step({a: np.array([1.0, 0.5, 0.5]) for a in env.agents})
time.sleep(0.5)
shot = screenshot(FB)
viewer = env._renderer
colours = bool(np.allclose(viewer.model.geom_rgba[viewer._geoms], uav_colors(
    env.batch.status[0], "destination", env.batch.destinations[0]), atol=1e-7))
shown = viewer.route is env.batch.network and viewer.window.model is viewer.model
env.close()
print(json.dumps(dict(colours=colours, shown=shown, spread=float(shot.std()))))
"""


@pytest.mark.gl
def test_human_mode_shows_a_network_in_the_window(xvfb, tmp_path):  # noqa: F811
    result = _child(HUMAN_NETWORK, xvfb, tmp_path)
    assert result == dict(colours=True, shown=True, spread=result["spread"])
    assert result["spread"] > 20
