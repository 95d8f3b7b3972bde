"""Watching live: render_mode="human" (MuJoCo's passive viewer) and ``python -m
mjcorridor.scene view``.

The window tests start their own X server (Debian's ``xvfb``: ``Xvfb -displayfd`` picks a
free display number) and run in a child process with ``MUJOCO_GL=glfw`` and that DISPLAY;
this process renders off-screen with EGL. Screenshots are Xvfb's framebuffer, which
``-fbdir`` keeps in an XWD file. Without a display, "human" and ``scene view`` must fail
with one line; the reload loop of ``scene view`` is also driven with a fake window.
"""

from __future__ import annotations

import json
import os
import queue
import re
import shutil
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import mjcorridor as mjc
from mjcorridor import cli, names, scene
from mjcorridor.render import NoDisplayError
from mjcorridor.routes import make_route
from mjcorridor.scene.__main__ import main as scene_cli
from mjcorridor.scene.view import view

ROOT = Path(__file__).resolve().parents[1]
MODES = ["kinematic", "physics"]

XWD_READER = '''
import struct
import numpy as np

def screenshot(path):
    """The X screen as RGB (H, W, 3) uint8, from Xvfb's XWD framebuffer file."""
    raw = open(path, "rb").read()
    f = struct.unpack(">25I", raw[:100])
    header, width, height, bytes_per_line, colors = f[0], f[4], f[5], f[12], f[19]
    start = header + 12 * colors
    pixels = np.frombuffer(raw[start:start + bytes_per_line * height], np.uint8)
    return pixels.reshape(height, bytes_per_line)[:, :4 * width].reshape(
        height, width, 4)[..., 2::-1].copy()       # BGRX, little-endian
'''


class Xvfb:
    """A virtual X server on a free display, its framebuffer in `fbdir`."""

    def __init__(self, fbdir: Path):
        self.fbdir = fbdir
        read, write = os.pipe()
        self.proc = subprocess.Popen(
            ["Xvfb", "-displayfd", str(write), "-screen", "0", "1280x1024x24", "-fbdir",
             str(fbdir), "-nolisten", "tcp"], pass_fds=(write,), stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE)
        os.close(write)
        with os.fdopen(read) as pipe:      # Xvfb writes the number once it is ready
            number = pipe.readline().strip()
        if not number.isdigit():
            self.close()
            raise RuntimeError(f"Xvfb did not start: {self.proc.stderr.read().decode()[-500:]}")
        self.display = f":{number}"
        self.framebuffer = fbdir / "Xvfb_screen0"

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


@pytest.fixture(scope="module")
def xvfb(tmp_path_factory):
    if shutil.which("Xvfb") is None:
        pytest.skip("Xvfb is not installed (apt-get install xvfb libglx-mesa0; "
                    "bash run.sh test installs them as root)")
    server = Xvfb(tmp_path_factory.mktemp("xvfb"))
    yield server
    server.close()


def _child(code: str, xvfb: Xvfb, out: Path, timeout: float = 180, **env) -> dict:
    """Run `code` (XWD_READER is in scope, FB the framebuffer, OUT a folder) in a child on
    the X server with MUJOCO_GL=glfw; returns the JSON it printed as its last line."""
    script = XWD_READER + f"\nFB = {str(xvfb.framebuffer)!r}\nOUT = {str(out)!r}\n" + \
        textwrap.dedent(code)
    done = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout,
                          env={**os.environ, "DISPLAY": xvfb.display, "MUJOCO_GL": "glfw",
                               **env})
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def _not_blank(image: np.ndarray) -> bool:
    """Many colours and a real spread of them: a rendered scene, not one flat fill."""
    colours = np.unique(image[::4, ::4].reshape(-1, 3), axis=0)
    return len(colours) > 200 and image.std() > 20


HUMAN = """
import json, threading, time
import mujoco
import numpy as np
import mjcorridor as mjc
from mjcorridor.render import STATUS_RGBA
before = screenshot(FB)
env = mjc.parallel_env(route="cttc", num_uavs=4, mode=MODE, seed=0, test=True,
                       render_mode="human", config=mjc.EnvConfig(
                           obstacles=mjc.ObstacleConfig(static=1, mobile=1)))
obs, _ = env.reset(seed=0)
policy = mjc.ScriptedPolicy(env.batch.config)
viewer = env._renderer
assert viewer.is_running()
start, steps, shots, last = time.perf_counter(), 0, [], dict(obs)
for t in range(20):
    last.update(obs)
    batch_obs = {k: np.stack([last[a][k] for a in env.possible_agents])[None]
                 for k in ("self", "neighbors", "mask")}
    act = policy.act(batch_obs)[0]
    obs, *_ = env.step({a: act[i] for i, a in enumerate(env.possible_agents) if a in env.agents})
    steps += 1
    if t in (0, 19):
        time.sleep(0.5)         # the viewer draws what step() synced at its next refresh
        shots.append(screenshot(FB))
elapsed = time.perf_counter() - start - 1.0
assert env.render() is None
flying = int((env.batch.status[0] == mjc.FLYING).sum())
cam = viewer.window.cam
camera = [int(cam.type), int(cam.fixedcamid), viewer.model.camera(cam.fixedcamid).name]
colours = bool(np.allclose(viewer.model.geom_rgba[viewer._geoms],
                           [STATUS_RGBA[int(s)] for s in env.batch.status[0]]))
scn = viewer.window.user_scn
kinds = [int(scn.geoms[i].type) for i in range(scn.ngeom)]
user_geoms = dict(capsules=kinds.count(int(mujoco.mjtGeom.mjGEOM_CAPSULE)),
                  spheres=kinds.count(int(mujoco.mjtGeom.mjGEOM_SPHERE)))
old_route, old_model = env.batch.routes[0], viewer.window.model
env.reset(seed=1)                 # a new episode on a new route: the same window shows it
new_episode = dict(new_route=env.batch.routes[0] is not old_route,
                   shown=viewer.route is env.batch.routes[0]
                   and viewer.window.model is viewer.model is not old_model,
                   camera=viewer.model.camera(viewer.window.cam.fixedcamid).name,
                   running=viewer.is_running())
env.close()
time.sleep(0.2)
np.save(f"{OUT}/before.npy", before)
np.save(f"{OUT}/first.npy", shots[0])
np.save(f"{OUT}/last.npy", shots[1])
print(json.dumps(dict(steps=steps, elapsed=elapsed, flying=flying, camera=camera,
                      user_geoms=user_geoms, colours=colours, new_episode=new_episode,
                      running=viewer.is_running(),
                      threads=[t.name for t in threading.enumerate()])))
"""


@pytest.mark.gl
@pytest.mark.parametrize("mode", MODES)
def test_human_mode_opens_a_window_and_runs_20_steps(xvfb, tmp_path, mode):
    result = _child(f"MODE = {mode!r}\n" + HUMAN, xvfb, tmp_path)
    assert result["steps"] == 20 and result["flying"] > 0
    fps = mjc.CorridorParallelEnv.metadata["render_fps"]
    assert result["elapsed"] >= 0.9 * 19 / fps          # paced at render_fps
    assert result["camera"] == [2, result["camera"][1], names.OVERVIEW_CAMERA]  # fixed camera
    assert result["colours"]                            # UAVs coloured by status
    # Halos (UAVs and obstacles: overview camera) and trails, as in the MP4s.
    assert result["user_geoms"]["spheres"] == 4 + 2 and result["user_geoms"]["capsules"] >= 20
    assert result["new_episode"] == dict(new_route=True, shown=True,
                                         camera=names.OVERVIEW_CAMERA, running=True)
    assert not result["running"] and result["threads"] == ["MainThread"]
    before, first, last = (np.load(tmp_path / f"{n}.npy") for n in ("before", "first", "last"))
    assert not _not_blank(before) and _not_blank(first) and _not_blank(last)
    assert np.abs(last.astype(int) - first).max() > 50  # the window follows the steps


RENDER_TEST = """
import json, threading
from pettingzoo.test import render_test
from pettingzoo.utils.conversions import parallel_to_aec
import mjcorridor as mjc
render_test(lambda render_mode: parallel_to_aec(mjc.parallel_env(
    route="cttc", num_uavs=3, seed=0, render_mode=render_mode, render_size=(160, 120))))
print(json.dumps(dict(threads=[t.name for t in threading.enumerate()])))
"""


@pytest.mark.gl
def test_pettingzoo_render_test_passes(xvfb, tmp_path):
    assert mjc.CorridorParallelEnv.metadata["render_modes"] == ["human", "rgb_array"]
    assert _child(RENDER_TEST, xvfb, tmp_path)["threads"] == ["MainThread"]


SECOND_WINDOW = """
import json, threading
import numpy as np
import mjcorridor as mjc
from mjcorridor.render import LiveViewer, Window, WindowOpenError
from pettingzoo.test import render_test
from pettingzoo.utils.conversions import parallel_to_aec

def make(**kw):
    return mjc.parallel_env(route="cttc", num_uavs=3, seed=0, render_size=(160, 120), **kw)

def refusal(call):
    try:
        call()
    except WindowOpenError as err:
        return str(err)
    return None

first = make(render_mode="human")
first.reset(seed=0)
second = make(render_mode="human")
rng, positions = second.batch.rng.bit_generator.state, second.batch.positions.copy()
messages = [refusal(lambda: second.reset(seed=1)),
            refusal(lambda: LiveViewer(first.batch.routes[0], 3)),
            refusal(lambda: Window(first._renderer.model, first._renderer.data)),
            refusal(lambda: render_test(lambda render_mode: parallel_to_aec(
                make(render_mode=render_mode))))]
unchanged = (second.agents == [] and second._renderer is None
             and second.batch.rng.bit_generator.state == rng
             and np.array_equal(second.batch.positions, positions))
first.step({a: np.full(3, 0.5) for a in first.agents})     # the first window goes on
first_running = first._renderer.is_running()
first.close()
second.reset(seed=1)                                          # its window opens now
second_running = second._renderer.is_running()
second.close()
render_test(lambda render_mode: parallel_to_aec(make(render_mode=render_mode)))
print(json.dumps(dict(messages=messages, unchanged=unchanged, first_running=first_running,
                      second_running=second_running,
                      threads=[t.name for t in threading.enumerate()])))
"""


@pytest.mark.gl
def test_a_second_window_is_refused_in_one_line_not_a_crash(xvfb, tmp_path):
    """MuJoCo's passive viewer segfaults when a second window opens in one process: every
    way to a second window (an env's reset, LiveViewer, Window, PettingZoo's render_test)
    is refused with one line, the refused env unchanged; once the first is closed the
    second opens (the child would die of the segfault before printing otherwise)."""
    result = _child(SECOND_WINDOW, xvfb, tmp_path)
    for message in result["messages"]:
        assert message is not None and len(message.splitlines()) == 1
        assert "one open already" in message and "close()" in message
        assert "rgb_array" in message
    assert result["unchanged"] and result["first_running"] and result["second_running"]
    assert result["threads"] == ["MainThread"]


@pytest.mark.parametrize("display", [None, ":4321"])
def test_human_mode_without_a_display_raises_one_line(monkeypatch, display):
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    if display is None:
        monkeypatch.delenv("DISPLAY", raising=False)
    else:
        monkeypatch.setenv("DISPLAY", display)      # no X server there
    with pytest.raises(NoDisplayError) as err:
        mjc.parallel_env(route="cttc", num_uavs=2, render_mode="human")
    message = str(err.value)
    assert isinstance(err.value, RuntimeError) and isinstance(err.value, ValueError)
    assert len(message.splitlines()) == 1
    assert "display" in message and "rgb_array" in message
    assert (display or "DISPLAY is not set") in message


def test_headless_modes_never_wait(monkeypatch):
    def no_sleep(_):
        raise AssertionError("a headless render mode slept")
    monkeypatch.setattr("mjcorridor.render.time.sleep", no_sleep)
    env = mjc.parallel_env(route="cttc", num_uavs=2, seed=0, test=True)
    env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(10):
        if env.agents:
            env.step({a: np.full(3, 0.5) for a in env.agents})
    assert env.render() is None and time.perf_counter() - start < 1.0


@pytest.mark.gl
def test_rgb_array_frames_have_trails_and_never_wait(monkeypatch):
    def no_sleep(_):
        raise AssertionError("rgb_array slept")
    monkeypatch.setattr("mjcorridor.render.time.sleep", no_sleep)
    env = mjc.parallel_env(route="cttc", num_uavs=2, seed=0, test=True,
                           render_mode="rgb_array", render_size=(160, 120), camera="tracking")
    env.reset(seed=0)
    for _ in range(6):
        env.step({a: np.full(3, 0.5) for a in env.agents})
    assert env.agents
    state = env._state()
    assert state["trail"].shape == (6, 2, 3)
    with_trail = env.render()
    env._history[:] = env._history[-1:]
    assert env.render().shape == with_trail.shape == (120, 160, 3)
    assert np.abs(env.render().astype(int) - with_trail).max() > 0
    env.close()


# ------------------------------------------------------------------ scene view


def _set_field(path: Path, k: int, field: str, data: str) -> None:
    name = names.corridor_field(k, field)
    text, count = re.subn(rf'(name="{name}" data=")[^"]*(")', rf"\g<1>{data}\g<2>",
                          path.read_text())
    assert count == 1
    path.write_text(text)


def _lengthen_last_lane(path: Path, extra: float) -> float:
    """Make corridor 3 (the last lane of cttc) `extra` longer at its exit, as a user would:
    its centre (field 'anchor') moves by extra/2 along field 'direction'. Returns the new
    length."""
    _, fields = scene.corridor_fields(scene.read_route(path).corridors[3])
    anchor = fields["anchor"] + extra / 2 * fields["direction"]
    _set_field(path, 3, "anchor", " ".join(repr(float(x)) for x in anchor))
    _set_field(path, 3, "length", repr(float(fields["length"][0] + extra)))
    return float(fields["length"][0] + extra)


@pytest.fixture
def cttc_file(tmp_path):
    route = make_route("cttc", rng=np.random.default_rng(0), test=True)
    return scene.save(route, 2, tmp_path / "cttc.xml")


class FakeWindow:
    """Stands in for render.Window; each sync() may run the next scripted edit."""

    def __init__(self, model, data, edits):
        self.models, self.messages, self.edits = [model], [], list(edits)
        self.syncs, self.closed = 0, False

    def is_running(self):
        return not self.closed

    def load(self, model, data):
        self.models.append(model)

    def sync(self):
        self.syncs += 1
        if self.edits and self.syncs % 2 == 0:
            self.edits.pop(0)()

    def message(self, text, detail=""):
        self.messages.append((text, detail))

    def close(self):
        self.closed = True


def _lane_length(model) -> float:
    """Distance between the discs of corridor 3 (the last lane of cttc) in a compiled scene."""
    return float(np.linalg.norm(model.site(names.disc(4)).pos - model.site(names.disc(3)).pos))


def _tube_extent(model) -> float:
    """The longest side of corridor 3's mesh (MuJoCo aligns a mesh with its principal axes:
    a lane's length)."""
    mesh = model.mesh(names.corridor(3))
    start = mesh.vertadr[0]
    return float(np.ptp(model.mesh_vert[start:start + mesh.vertnum[0]], axis=0).max())


def test_scene_view_reloads_after_each_edit_and_says_when_to_regen(cttc_file, capsys):
    length = scene.load_route(cttc_file).corridors[3].length
    edits = [lambda: _lengthen_last_lane(cttc_file, 6.0),
             lambda: scene_cli(["regen", str(cttc_file)])]
    windows = []

    def factory(model, data):
        windows.append(FakeWindow(model, data, edits))
        return windows[-1]

    reloads = view(cttc_file, viewer_factory=factory, poll=0.01, max_reloads=2, timeout=30)
    assert reloads == 2
    (window,) = windows
    assert window.closed and len(window.models) == 3
    first, stale, regenerated = window.models
    assert window.messages[0] == ("showing it, meshes up to date", "")
    assert window.messages[1][0] == "reloaded, meshes STALE (corridor_3)"
    assert f"mjcorridor.scene regen {cttc_file}" in window.messages[1][1]
    assert window.messages[2] == ("reloaded, meshes up to date", "")
    # Stale: the file's old tube and discs are still shown; after regen, the longer lane.
    np.testing.assert_array_equal(first.mesh_vert, stale.mesh_vert)
    assert _lane_length(first) == pytest.approx(length, abs=1e-3) == _lane_length(stale)
    assert _lane_length(regenerated) == pytest.approx(length + 6.0, abs=1e-3)   # XML digits
    assert _tube_extent(first) == pytest.approx(length, abs=0.05)
    assert _tube_extent(regenerated) == pytest.approx(length + 6.0, abs=0.05)
    printed = [line for line in capsys.readouterr().out.splitlines()
               if not line.startswith("regenerated")]          # the regen command's line
    assert printed[0] == f"{cttc_file}: showing it, meshes up to date"
    assert [line.split(": ")[1] for line in printed] == [m[0] for m in window.messages]

    # Bad edits keep the last good version and say why, in one line; a good one reloads.
    good = cttc_file.read_text()
    negative = re.sub(r'(name="corridor_3_length" data=")[^"]*', r"\g<1>-2", good)
    edits[:] = [lambda: cttc_file.write_text(good.replace("</mujoco>", "")),  # a broken save
                lambda: cttc_file.write_text(negative),
                lambda: cttc_file.write_text(good)]
    windows.clear()
    assert view(cttc_file, viewer_factory=factory, poll=0.01, max_reloads=1, timeout=30) == 1
    (window,) = windows
    errors = [m for m in window.messages if m[0].startswith("error")]
    assert [m[0] for m in window.messages] == [
        "showing it, meshes up to date", *["error (still showing the last good version)"] * 2,
        "reloaded, meshes up to date"]
    assert "not a valid XML file" in errors[0][1]
    assert errors[1][1] == "corridor_3: field 'length' must be positive, got -2"
    assert len(window.models) == 2
    assert all("\n" not in text for m in window.messages for text in m)


def test_scene_view_without_a_display_is_one_error_line(cttc_file, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(NoDisplayError, match="check"):
        view(cttc_file)
    capsys.readouterr()
    with pytest.raises(SystemExit) as done:       # the command line, as python -m runs it
        cli.run(scene_cli, ["view", str(cttc_file)])
    out, err = capsys.readouterr()
    assert done.value.code == 2 and out == ""
    assert len(err.splitlines()) == 1 and err.startswith("error: ") and "no display" in err


VIEW = """
import json, threading, time
import numpy as np
import mujoco
from pathlib import Path
from mjcorridor.render import Window
from mjcorridor.scene import regen
from mjcorridor.scene.view import view
path = Path(PATH)
log = []

class Recording(Window):
    def sync(self):
        super().sync()
        log.append(len(log))
        if len(log) == 10:
            with self.lock():             # the user moves the camera ...
                self.cam.type = mujoco.mjtCamera.mjCAMERA_FREE
                self.cam.azimuth, self.cam.distance = 33.0, 70.0
                self.cam.lookat[:] = (20.0, 0.0, 12.0)
        if len(log) == 20:                # ... edits the file and runs regen
            time.sleep(0.5)
            shots.append(screenshot(FB))
            path.write_text(Path(EDITED).read_text())
            regen(path)

    def load(self, model, data):
        super().load(model, data)
        for _ in range(5):
            super().sync()
            time.sleep(0.1)
        shots.append(screenshot(FB))

shots, windows = [], []
def factory(model, data):
    windows.append(Recording(model, data, camera="overview"))
    return windows[0]

reloads = view(path, viewer_factory=factory, poll=0.05, max_reloads=1, timeout=60)
time.sleep(0.2)
w = windows[0]
cam = w.cam
np.save(f"{OUT}/a.npy", shots[0])
np.save(f"{OUT}/b.npy", shots[1])
print(json.dumps(dict(reloads=reloads, nmesh_vert=int(w.model.nmeshvert),
                      cam=[int(cam.type), float(cam.azimuth), float(cam.distance),
                           [float(x) for x in cam.lookat]],
                      running=w.is_running(),
                      threads=[t.name for t in threading.enumerate()])))
"""


@pytest.mark.gl
def test_scene_view_in_mujocos_viewer_reloads_and_keeps_the_camera(xvfb, tmp_path, cttc_file):
    edited = tmp_path / "edited" / cttc_file.name
    edited.parent.mkdir()
    shutil.copy(cttc_file, edited)
    length = _lengthen_last_lane(edited, 8.0)
    code = f"PATH = {str(cttc_file)!r}\nEDITED = {str(edited)!r}\n" + VIEW
    result = _child(code, xvfb, tmp_path)
    assert result["reloads"] == 1 and not result["running"]
    assert result["threads"] == ["MainThread"]
    assert result["cam"][:3] == [0, 33.0, 70.0] and result["cam"][3] == [20.0, 0.0, 12.0]
    a, b = np.load(tmp_path / "a.npy"), np.load(tmp_path / "b.npy")
    assert _not_blank(a) and _not_blank(b) and np.abs(a.astype(int) - b).max() > 50
    assert scene.load_route(cttc_file).corridors[3].length == pytest.approx(length)


def _lines(stream) -> queue.Queue:
    """The lines of `stream`, read by a thread (get them with a timeout)."""
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(line) for line in stream], daemon=True).start()
    return lines


@pytest.mark.gl
def test_scene_view_command_reloads_on_an_edit(xvfb, cttc_file):
    proc = subprocess.Popen([sys.executable, "-m", "mjcorridor.scene", "view", str(cttc_file),
                             "--poll", "0.05"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "DISPLAY": xvfb.display, "MUJOCO_GL": "glfw"})
    lines = _lines(proc.stdout)
    try:
        assert lines.get(timeout=120).strip() == f"{cttc_file}: showing it, meshes up to date"
        _set_field(cttc_file, 0, "radius", "2.5")
        second = lines.get(timeout=60)
        assert "error (still showing the last good version)" in second
        assert "set field 'radius' of both to the same value" in second
        _set_field(cttc_file, 0, "radius", "2")
        assert "reloaded, meshes up to date" in lines.get(timeout=60)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(30) == 130 and proc.stderr.read().strip().endswith("interrupted")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
