"""``python -m mjcorridor.scene view FILE``: a scene file in MuJoCo's viewer, reloaded when
it changes, so that editing a corridor is a loop of edit and look.

The window shows the file as MuJoCo loads it (tubes from its mesh files). After an edit of
a corridor number the meshes are stale until ``regen`` rebuilds them: the window and the
terminal say which corridors and give the ``regen`` command; ``regen`` changes the file
again and the viewer reloads the new tubes. A bad edit (a broken XML, a bad parameter)
keeps the last good version on screen and shows the one-line error. A reload rebuilds the
model from the file and keeps the camera.
"""

from __future__ import annotations

import hashlib
import re
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, TextIO

from .. import names
from .files import REGEN_HINT, read_layout, read_obstacles, stale_meshes

HEADLESS_HINT = ("on a headless machine `python -m mjcorridor.scene check FILE` validates "
                 "it and `python eval/render_rollout.py --route FILE` renders it to an MP4 "
                 "(or use render_mode='rgb_array')")


class Viewer(Protocol):
    """What ``view`` needs of a window (render.Window is one)."""

    def is_running(self) -> bool: ...
    def load(self, model, data) -> None: ...
    def sync(self) -> None: ...
    def message(self, text: str | None, detail: str = "") -> None: ...
    def close(self) -> None: ...


@dataclass(frozen=True)
class Loaded:
    """A scene file compiled as it is: model, data, and the corridors whose meshes are
    stale or missing (empty when the meshes are up to date) with the command that fixes
    them."""

    model: object
    data: object
    stale: tuple[str, ...]
    hint: str

    @property
    def status(self) -> tuple[str, str]:
        """(headline, detail) for the window and the terminal."""
        if not self.stale:
            return "meshes up to date", ""
        return f"meshes STALE ({', '.join(self.stale)})", self.hint


def load(path: str | Path) -> Loaded:
    """Compile a scene file (validating its corridor, network and obstacle parameters
    first);
    raises ValueError with one line on a bad file."""
    import mujoco
    path = Path(path)
    route = read_layout(path)
    read_obstacles(path, route)
    prefix = f"{path}: "
    stale = tuple(m.group(1) for message in stale_meshes(path, route)
                  if (m := re.match(rf"(?:.* of )?({names.CORRIDOR_PREFIX}\d+) ",
                                    message.removeprefix(prefix))))
    # MuJoCo caches mesh files by path and mtime in whole seconds: a regen within the same
    # second as the last load would get the old tubes back.
    mujoco.mj_clearCache(mujoco.mj_getCache())
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except Exception as err:  # mujoco raises ValueError, with several lines
        lines = str(err).strip().splitlines() or [type(err).__name__]
        raise ValueError(f"{path}: MuJoCo cannot load it: {lines[0]}") from None
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return Loaded(model, data, stale, REGEN_HINT.format(path=path))


def signature(path: str | Path) -> tuple:
    """What changes when the file or its meshes do: a hash of the XML, and the name, size,
    mtime and first line (the hash of the parameters it was made from) of every file of
    its mesh folder (``<stem>_meshes``). A missing file is None."""
    path = Path(path)
    try:
        xml = hashlib.sha1(path.read_bytes()).hexdigest()
    except OSError:
        xml = None
    meshes = []
    for f in sorted(path.with_name(f"{path.stem}_meshes").glob("*")):
        try:
            st = f.stat()
            with f.open("rb") as handle:
                first = handle.readline(200)
        except OSError:
            meshes.append((f.name, None))
        else:
            meshes.append((f.name, st.st_size, st.st_mtime_ns, first))
    return xml, tuple(meshes)


def default_viewer(model, data):
    """MuJoCo's passive viewer through the scene's overview camera (render.Window)."""
    from ..render import Window
    return Window(model, data, camera=names.OVERVIEW_CAMERA,
                  what="python -m mjcorridor.scene view", hint=HEADLESS_HINT)


def view(path: str | Path, viewer_factory: Callable[[object, object], Viewer] | None = None,
         poll: float = 0.25, max_reloads: int | None = None, timeout: float | None = None,
         out: TextIO | None = None) -> int:
    """Show the scene file `path` and reload it whenever it (or a mesh) changes, until the
    window is closed, `max_reloads` reloads were done or `timeout` seconds passed.

    viewer_factory(model, data): the window (default: MuJoCo's passive viewer, which
    raises render.NoDisplayError without a display); poll: seconds between looks at the
    file. Each load prints one line to `out` (default stdout) and shows it in the window.
    A bad first load raises ValueError; a bad later one keeps the last good model.
    Returns the number of reloads.
    """
    path = Path(path)
    out = sys.stdout if out is None else out
    loaded = load(path)
    seen = signature(path)
    window = (viewer_factory or default_viewer)(loaded.model, loaded.data)
    started, reloads = time.monotonic(), 0

    def report(text: str, detail: str = "") -> None:
        print(f"{path}: {text}" + (f": {detail}" if detail else ""), file=out, flush=True)
        window.message(text, detail)

    # Ctrl-C stops the loop at its next look at the file, not inside the viewer's calls
    # (a KeyboardInterrupt raised within them could leave its thread unable to end)
    interrupted = threading.Event()
    in_main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, lambda *_: interrupted.set()) if in_main else None
    try:
        report(f"showing it, {loaded.status[0]}", loaded.status[1])
        window.sync()
        while window.is_running() and not interrupted.is_set():
            if max_reloads is not None and reloads >= max_reloads:
                break
            if timeout is not None and time.monotonic() - started >= timeout:
                break
            time.sleep(poll)
            now = signature(path)
            if now != seen:
                seen = now
                try:
                    loaded = load(path)
                except (ValueError, OSError) as err:
                    text = str(err).splitlines()[0] if str(err) else type(err).__name__
                    report("error (still showing the last good version)",
                           text.removeprefix(f"{path}: "))
                else:
                    window.load(loaded.model, loaded.data)
                    reloads += 1
                    report(f"reloaded, {loaded.status[0]}", loaded.status[1])
            window.sync()
    finally:
        window.close()
        if in_main:
            signal.signal(signal.SIGINT, previous or signal.default_int_handler)
    if interrupted.is_set():
        raise KeyboardInterrupt
    return reloads

