"""Headless rendering: frames, colours, MP4 output, GL backend errors, and that rendering
never changes the simulation; obstacles in frames, recordings and the CLI."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import pytest

import mjcorridor as mjc
from mjcorridor import (
    ARRIVED,
    BREACHED,
    COLLIDED,
    FLYING,
    OBSTACLE,
    STATUS_NAMES,
    TIMEOUT,
    CorridorBatch,
    names,
)
from mjcorridor.evaluation.render_rollout import main as render_rollout
from mjcorridor.policies import ScriptedPolicy
from mjcorridor.render import GL_PACKAGES, STATUS_RGBA, FrameRenderer, replay, rollout

pytestmark = pytest.mark.gl

HAS_PHYSICS = importlib.util.find_spec("mjcorridor.physics") is not None
MODES = ["kinematic", pytest.param("physics", marks=pytest.mark.skipif(
    not HAS_PHYSICS, reason="mjcorridor.physics is not written yet"))]


def _batch(mode="kinematic", uavs=4):
    return CorridorBatch(num_worlds=1, num_uavs=uavs, route="cttc", mode=mode, seed=3, test=True)


@pytest.mark.parametrize("mode", MODES)
def test_replayed_frames_have_the_right_shape_and_change_while_uavs_move(mode):
    batch = _batch(mode)
    recording = rollout(batch, ScriptedPolicy(batch.config), seed=3, max_steps=16)
    with FrameRenderer(recording.route, 4, batch.config, 320, 240) as renderer:
        frames = np.stack(list(replay(recording, renderer)))
    assert frames.shape == (17, 240, 320, 3) and frames.dtype == np.uint8
    assert frames.std(axis=0).max() > 0
    moved = np.abs(np.diff(recording.positions, axis=0)).max(axis=(1, 2)) > 0.5
    assert moved.sum() >= 8
    changed = np.abs(np.diff(frames.astype(int), axis=0)).max(axis=(1, 2, 3)) > 0
    assert np.all(changed[moved])


def _centre_pixel(status: int) -> np.ndarray:
    """Centre pixel of a tracking view of one UAV above the first lane (no tube tints it)."""
    batch = _batch(uavs=1)
    batch.reset(seed=0)
    above = batch.routes[0].corridors[0].centerline(np.array([0.5])) + [0.0, 0.0, 5.0]
    with FrameRenderer(batch.routes[0], 1, batch.config, 320, 240, "tracking") as renderer:
        frame = renderer.frame(above, np.array([status]))
    return frame[120, 160].astype(int)


def test_each_uav_is_drawn_in_the_colour_of_its_status():
    palette = {s: np.array(c[:3]) / max(c[:3]) for s, c in STATUS_RGBA.items()}
    assert set(palette) == set(range(len(STATUS_NAMES)))
    for status in (FLYING, ARRIVED, COLLIDED, BREACHED, TIMEOUT, OBSTACLE):
        pixel = _centre_pixel(status)
        seen = pixel / pixel.max()
        nearest = min(palette, key=lambda s: np.linalg.norm(palette[s] - seen))
        assert nearest == status, (status, pixel)


@pytest.mark.parametrize("mode", MODES)
def test_rendering_does_not_change_the_simulation(mode):
    def run(render: bool):
        batch = _batch(mode)
        policy = ScriptedPolicy(batch.config)
        obs, _ = batch.reset(seed=5)
        renderer = FrameRenderer(batch.routes[0], 4, batch.config, 160, 120) if render else None
        positions, status = [batch.positions.copy()], [batch.status.copy()]
        for _ in range(25):
            obs, *_ = batch.step(policy.act(obs))
            if renderer is not None:
                renderer.frame(batch.positions[0], batch.status[0], np.stack(positions)[-5:, 0],
                               batch.routes[0])
            positions.append(batch.positions.copy())
            status.append(batch.status.copy())
        if renderer is not None:
            renderer.close()
        return np.stack(positions), np.stack(status)

    plain, rendered = run(False), run(True)
    assert np.array_equal(plain[0], rendered[0]) and np.array_equal(plain[1], rendered[1])


def test_render_rollout_writes_one_mp4_frame_per_recorded_state(tmp_path, capsys):
    out = tmp_path / "clip.mp4"
    result = render_rollout(["--policy", "scripted", "--route", "cttc", "--uavs", "3",
                             "--size", "160x120", "--max-steps", "20", "--fps", "8",
                             "--out", str(out), "--quiet"])
    assert result.frames == result.recording.steps + 1 == 21
    with imageio.get_reader(str(out)) as reader:
        frames = [f for f in reader]
        meta = reader.get_meta_data()
    assert meta["codec"] == "h264" and meta["fps"] == pytest.approx(8)
    assert len(frames) == 21 and frames[0].shape == (120, 160, 3)
    assert imageio.imread(result.still).shape == (120, 160, 3)
    printed = capsys.readouterr().out
    assert str(out) in printed and str(result.still) in printed
    rows = {line.split()[0]: line.split()[1:] for line in printed.splitlines()
            if line.startswith("uav_")}
    for i, status in enumerate(result.recording.status[-1]):
        travel = result.recording.flight_steps[i] if status == ARRIVED else "-"
        assert rows[names.uav(i)] == [STATUS_NAMES[status], str(travel)]


def test_render_rollout_runs_on_a_scene_file(tmp_path):
    from mjcorridor import scene
    six = Path(__file__).resolve().parents[1] / "assets" / "scenes" / "six.xml"
    path = scene.save(scene.load_route(six), 2, tmp_path / "six.xml")
    result = render_rollout(["--route", str(path), "--uavs", "2", "--size", "160x120",
                             "--max-steps", "3", "--camera", "tracking", "--out",
                             str(tmp_path / "six.mp4"), "--quiet"])
    assert result.recording.route.spec == "cttctc" and result.frames == 4


def test_bad_renderer_arguments_are_refused():
    batch = _batch(uavs=2)
    batch.reset(seed=0)
    with pytest.raises(ValueError, match="camera"):
        FrameRenderer(batch.routes[0], 2, camera="side")
    with pytest.raises(ValueError, match="width"):
        FrameRenderer(batch.routes[0], 2, width=4000)
    with FrameRenderer(batch.routes[0], 2, width=64, height=48) as renderer, \
            pytest.raises(ValueError, match=r"positions must be \(2, 3\)"):
        renderer.frame(np.zeros((3, 3)), np.zeros(3))


SNIPPET = """
import mjcorridor.scene  # imports mujoco before any GL backend is chosen
import numpy as np, os
from mjcorridor import CorridorBatch
from mjcorridor.render import FrameRenderer, GLBackendError
b = CorridorBatch(1, 1, "c", seed=0); b.reset()
try:
    with FrameRenderer(b.routes[0], 1, width=32, height=24) as r:
        print("OK", os.environ["MUJOCO_GL"], r.frame(b.positions[0], b.status[0]).shape)
except GLBackendError as err:
    print("ERROR", err)
"""


def _run_snippet(**env):
    clean = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    done = subprocess.run([sys.executable, "-c", SNIPPET], env={**clean, **env},
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


@pytest.mark.parametrize("env", [{"PYOPENGL_PLATFORM": "bogus"},
                                 {"MUJOCO_GL": "egl", "PYOPENGL_PLATFORM": "bogus"}])
def test_unusable_gl_backend_error_names_the_packages(env):
    out = _run_snippet(**env)
    assert out.startswith("ERROR") and len(out.splitlines()) == 1
    assert GL_PACKAGES["egl"] in out and GL_PACKAGES["osmesa"] in out


@pytest.mark.parametrize("backend", ["glx", "glfw"])
def test_a_window_backend_without_a_display_is_one_line_naming_the_cause(backend):
    """Not a traceback blaming the EGL packages."""
    out = _run_snippet(MUJOCO_GL=backend, DISPLAY="")
    assert out.startswith(f"ERROR MUJOCO_GL={backend} draws through a display, and none")
    assert len(out.splitlines()) == 1 and "apt-get" not in out


@pytest.mark.parametrize("argv", [["-m", "mjcorridor.bench", "--help"],
                                  ["-m", "mjcorridor", "scene", "check", "assets/scenes/c.xml"]],
                         ids=["bench", "mjcorridor-scene"])
def test_an_unknown_gl_backend_is_one_error_line_before_a_command_runs(argv):
    """MuJoCo raises at import on an unknown MUJOCO_GL, from whichever module imports it
    first: a command refuses it first, in one line (the scene commands import MuJoCo as
    they load: the `mjcorridor` command checks before it imports them)."""
    env = {**os.environ, "MUJOCO_GL": "foo"}
    done = subprocess.run([sys.executable, *argv], env=env, capture_output=True, text=True,
                          timeout=120, cwd=Path(__file__).resolve().parents[1])
    assert done.returncode == 2 and not done.stdout
    assert done.stderr.strip() == ("error: MUJOCO_GL=foo is not a GL backend MuJoCo knows "
                                   "(use egl or osmesa off-screen, glfw with a display)")


def test_gl_backend_is_chosen_automatically_after_mujoco_was_imported():
    out = _run_snippet()
    assert out.split()[:2] in (["OK", "egl"], ["OK", "osmesa"]) and out.endswith("(24, 32, 3)")


OBSTACLES = mjc.EnvConfig(obstacles=mjc.ObstacleConfig(static=1, mobile=1))


def _obstacle_frames():
    """Tracking views of two UAVs 3 apart above the first lane, their midpoint in the
    centre: without obstacles, with the static one there, and with the mobile one there."""
    batch = _batch(uavs=1)
    batch.reset(seed=0)
    route = batch.routes[0]
    lane = route.corridors[0]
    above = lane.centerline(np.array([0.5]))[0] + [0.0, 0.0, 5.0]
    side = lane.rotation[0] * 3.0
    uavs, status = np.stack([above - side, above + side]), np.array([FLYING, FLYING])
    away = above + 2 * side
    with FrameRenderer(route, 2, OBSTACLES, 320, 240, "tracking") as renderer:
        assert renderer.num_obstacles == 2
        return (renderer.frame(uavs, status),
                renderer.frame(uavs, status, obstacles=np.stack([above, away])),
                renderer.frame(uavs, status, obstacles=np.stack([away, above])))


def test_obstacles_are_drawn_static_grey_and_mobile_red():
    plain, static, mobile = (f.astype(int) for f in _obstacle_frames())
    assert np.abs(static - plain).max() > 50 and np.abs(mobile - plain).max() > 50
    grey, red, sky = static[120, 160], mobile[120, 160], plain[120, 160]
    assert np.abs(grey - sky).sum() > 60 and np.abs(red - sky).sum() > 60
    assert grey.max() - grey.min() < 0.25 * grey.max(), grey
    assert red[0] > 2.5 * red[1] and red[0] > 2.5 * red[2], red


def test_recording_stores_obstacle_positions_and_replays_them():
    batch = CorridorBatch(num_worlds=1, num_uavs=3, scenario="htransrl-l20", seed=1)
    recording = rollout(batch, ScriptedPolicy(batch.config), seed=1, max_steps=8)
    m = batch.config.obstacles.count
    assert recording.obstacle_positions.shape == (recording.steps + 1, m, 3)
    np.testing.assert_array_equal(recording.obstacle_kinds, batch.obstacle_kinds)
    np.testing.assert_array_equal(recording.obstacle_positions[-1], batch.obstacle_positions[0])
    moved = np.linalg.norm(np.diff(recording.obstacle_positions, axis=0), axis=-1)
    mobile = recording.obstacle_kinds == 1
    assert (moved[:, mobile] > 0.4).all() and (moved[:, ~mobile] < 0.05).all()
    with FrameRenderer(recording.route, 3, batch.config, 160, 120) as renderer:
        frames = list(replay(recording, renderer))
        hidden = renderer.frame(recording.positions[-1], recording.status[-1])
    assert len(frames) == recording.steps + 1
    assert np.abs(frames[-1].astype(int) - hidden).max() > 0      # the obstacles show
    plain = rollout(_batch(uavs=3), ScriptedPolicy(), seed=1, max_steps=2)
    assert plain.obstacle_positions is None and plain.obstacle_kinds is None


def test_render_rollout_takes_a_scenario(tmp_path, capsys):
    out = tmp_path / "l20.mp4"
    result = render_rollout(["--scenario", "htransrl-l20", "--uavs", "3", "--size", "160x120",
                             "--max-steps", "4", "--out", str(out), "--quiet"])
    assert result.frames == 5 and result.recording.route.spec == "cttcttc"
    assert result.recording.obstacle_positions.shape == (5, 7, 3)
    assert "4 static + 3 mobile obstacles (scenario htransrl-l20)" in capsys.readouterr().out
    for bad in (["--route", "cttc"], ["--test"], ["--no-test"]):
        with pytest.raises(SystemExit) as err:
            render_rollout(["--scenario", "htransrl-l20", *bad, "--out", str(out), "--quiet"])
        assert err.value.code == 2
    assert "not allowed with argument" in capsys.readouterr().err


def test_env_render_works_with_obstacles():
    env = mjc.parallel_env(scenario="htransrl-l20", num_uavs=3, render_mode="rgb_array",
                           render_size=(160, 120), seed=0)
    env.reset(seed=0)
    frame = env.render()
    env.step({a: np.full(3, 0.5) for a in env.agents})
    assert frame.shape == (120, 160, 3) and env.render().shape == (120, 160, 3)
    env.close()


# ------------------------------------------------------------------ quadrotors

QUAD = mjc.EnvConfig(physics=mjc.PhysicsConfig.quadrotor())


def _turn(axis, degrees) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a turn by `degrees` about `axis`."""
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    half = np.radians(degrees) / 2
    return np.r_[np.cos(half), np.sin(half) * axis]


def _pixel(renderer, point) -> np.ndarray:
    """(column, row) where the renderer's camera sees a world point (pinhole projection)."""
    m, d = renderer.model, renderer.data
    cam = m.camera(renderer.camera).id
    local = d.cam_xmat[cam].reshape(3, 3).T @ (np.asarray(point) - d.cam_xpos[cam])
    focal = 0.5 * renderer.height / np.tan(np.radians(m.cam_fovy[cam]) / 2)
    return np.array([0.5 * renderer.width + focal * local[0] / -local[2],
                     0.5 * renderer.height - focal * local[1] / -local[2]])


def test_quadrotor_parts_are_drawn_turned_to_the_attitude():
    """Every part's world pose is the body's: position p + R(q) r, orientation R(q) R_part;
    in the image the red front rotors sit where the camera projects them, so a turned
    quadrotor shows its turn (yaw 180 puts them behind, nose up lifts them)."""
    from mjcorridor.control import quat_to_matrix
    from mjcorridor.physics import airframe, quadrotor_parts
    from mjcorridor.scene.mjcf import quadrotor_scale

    batch = CorridorBatch(num_worlds=1, num_uavs=1, route="cttc", seed=3, test=True,
                          config=QUAD)
    batch.reset(seed=0)
    route = batch.routes[0]
    above = route.corridors[0].centerline(np.array([0.5]))[0] + [0.0, 0.0, 5.0]
    parts = quadrotor_parts(airframe(QUAD.physics), quadrotor_scale(QUAD))
    front = [p for p in parts if p.name.startswith("rotor") and p.pos[0] > 0]
    assert len(front) == 2
    seen = {}
    with FrameRenderer(route, 1, QUAD, 1280, 720, "tracking") as renderer:
        m, d = renderer.model, renderer.data
        for name, quat in {"level": _turn([0, 0, 1], 0), "yaw 180": _turn([0, 0, 1], 180),
                           "nose up 60": _turn([0, 1, 0], -60),
                           "rolled 45": _turn([1, 1, 0], 45)}.items():
            image = renderer.frame(above[None], np.array([FLYING]), attitudes=quat[None] * 3.0)
            turn = quat_to_matrix(quat)
            for part in parts:
                geom = m.geom(names.uav(0) if part.name == "core"
                              else f"{names.uav(0)}_{part.name}").id
                np.testing.assert_allclose(d.geom_xpos[geom], above + turn @ part.pos,
                                           atol=1e-9)
                np.testing.assert_allclose(d.geom_xmat[geom].reshape(3, 3),
                                           turn @ quat_to_matrix(np.asarray(part.quat)),
                                           atol=1e-9)
            expected = np.mean([_pixel(renderer, above + turn @ p.pos) for p in front], axis=0)
            red = (image[..., 0] > 140) & (image[..., 1] < 90) & (image[..., 2] < 90)
            rows, cols = np.nonzero(red)
            assert red.sum() > 30, name
            seen[name] = np.array([cols.mean(), rows.mean()])
            assert np.linalg.norm(seen[name] - expected) < 1.5, (name, seen[name], expected)
    for name in ("yaw 180", "nose up 60"):
        assert np.linalg.norm(seen[name] - seen["level"]) > 2.0, name


def test_bad_attitudes_are_refused():
    batch = _batch(uavs=2)
    batch.reset(seed=0)
    with FrameRenderer(batch.routes[0], 2, QUAD, 64, 48) as renderer:
        for bad, named in ((np.ones((2, 3)), "(2, 4)"), (np.zeros((2, 4)), "uav_0"),
                           (np.array([[1.0, 0, 0, 0], [np.nan, 0, 0, 0]]), "uav_1")):
            with pytest.raises(ValueError) as err:
                renderer.frame(batch.positions[0], batch.status[0], attitudes=bad)
            assert named in str(err.value) and "\n" not in str(err.value)


def test_render_rollout_draws_quadrotors_at_their_simulated_attitudes(tmp_path, capsys):
    out = tmp_path / "quad.mp4"
    result = render_rollout(["--physics", "quadrotor", "--uavs", "2", "--size", "160x120",
                             "--max-steps", "6", "--camera", "tracking", "--out", str(out),
                             "--quiet"])
    recording = result.recording
    assert result.frames == 7 and recording.attitudes.shape == (7, 2, 4)
    np.testing.assert_allclose(np.linalg.norm(recording.attitudes, axis=-1), 1.0, atol=1e-9)
    np.testing.assert_array_equal(recording.attitudes[0], np.tile([1.0, 0, 0, 0], (2, 1)))
    assert np.abs(recording.attitudes[1:, :, 1:]).max() > 1e-4      # they tilt to accelerate
    assert "physics mode (quadrotor bodies)" in capsys.readouterr().out
    with FrameRenderer(recording.route, 2, QUAD, 160, 120, "tracking") as renderer:
        frame = renderer.frame(recording.positions[-1], recording.status[-1],
                               attitudes=recording.attitudes[-1])
        assert renderer.model.geom(f"{names.uav(0)}_rotor_0") is not None
    assert frame.shape == (120, 160, 3)
    with pytest.raises(SystemExit) as err:
        render_rollout(["--physics", "quadrotor", "--mode", "kinematic", "--out", str(out)])
    assert err.value.code == 2
    assert "--physics" in capsys.readouterr().err


def test_env_render_draws_the_quadrotor_attitudes():
    env = mjc.parallel_env(route="cttc", num_uavs=2, mode="physics", render_mode="rgb_array",
                           render_size=(160, 120), config=QUAD, seed=0)
    env.reset(seed=0)
    for _ in range(3):
        env.step({a: np.array([1.0, 0.0, 0.5]) for a in env.agents})   # along the lane
    env.render()
    m, d = env._renderer.model, env._renderer.data
    adr = m.joint(names.uav(0)).qposadr[0]
    np.testing.assert_allclose(d.qpos[adr + 3:adr + 7], env.batch.attitudes[0, 0], atol=1e-12)
    assert abs(d.qpos[adr + 4:adr + 7]).max() > 1e-4
    env.close()


def _cyan_pixels(frame: np.ndarray) -> int:
    """Pixels close to the safety ring's colour (CHANGED_RGBA, shaded)."""
    rgb = frame.astype(float)
    return int(np.sum((rgb[..., 2] > 120) & (rgb[..., 1] > 0.7 * rgb[..., 2])
                      & (rgb[..., 0] < 0.45 * rgb[..., 2])))


def test_uavs_whose_action_the_filter_changed_get_a_ring():
    batch = _batch(uavs=2)
    batch.reset(seed=0)
    lane = batch.routes[0].corridors[0].centerline(np.array([0.3, 0.6])) + [0.0, 0.0, 5.0]
    with FrameRenderer(batch.routes[0], 2, batch.config, 320, 240, "tracking") as renderer:
        plain = renderer.frame(lane, np.array([FLYING, FLYING]))
        unchanged = renderer.frame(lane, np.array([FLYING, FLYING]), changed=np.zeros(2, bool))
        one = renderer.frame(lane, np.array([FLYING, FLYING]),
                             changed=np.array([True, False]))
        both = renderer.frame(lane, np.array([FLYING, FLYING]), changed=np.ones(2, bool))
        with pytest.raises(ValueError, match="changed must be"):
            renderer.frame(lane, np.array([FLYING, FLYING]), changed=np.ones(3, bool))
    assert np.array_equal(plain, unchanged)
    assert _cyan_pixels(plain) < _cyan_pixels(one) < _cyan_pixels(both)


def test_a_filtered_rollout_records_the_changed_uavs_and_renders_their_rings(tmp_path, capsys):
    out = tmp_path / "cbf.mp4"
    result = render_rollout(["--scenario", "htransrl-l20", "--uavs", "4", "--safety", "cbf",
                             "--size", "160x120", "--max-steps", "12", "--out", str(out),
                             "--quiet"])
    changed = result.recording.changed
    assert changed.shape == (13, 4) and changed.dtype == bool and not changed[0].any()
    assert f"{int(changed.sum())} UAV-steps changed" in capsys.readouterr().out
    plain = render_rollout(["--scenario", "htransrl-l20", "--uavs", "4", "--size", "160x120",
                            "--max-steps", "2", "--out", str(tmp_path / "plain.mp4"),
                            "--quiet"])
    assert plain.recording.changed is None
