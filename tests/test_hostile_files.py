"""Hostile and damaged policy files: every loader refuses them in one line and runs nothing.

A hostile file is a pickle whose loading would call a function (here: open a marker file
for writing, so the marker exists if any loader ever ran it). Damaged files are random
bytes, random bytes inside a valid zip container, truncations and single flipped bytes of
a real checkpoint. Loaders: load_checkpoint / load_policy / export_policy, the BenchMARL
loader and converter, and every command taking --policy / --policies / LABEL=PATH.
"""

from __future__ import annotations

import io
import pickle
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch

import mjcorridor as mjc
from mjcorridor import cli
from mjcorridor.evaluation import arrival as arrival_cli
from mjcorridor.evaluation import capacity, compare_modes, demo, render_rollout
from mjcorridor.transrl import NotACheckpoint, export_policy, load_checkpoint, load_policy

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "assets" / "policies" / "transrl-1.pt"


class Opener:
    """Pickles as a call of open(marker, "w"): loading it creates the marker file."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return open, (self.marker, "w")


def hostile_files(folder: Path) -> list[tuple[Path, Path]]:
    """(file, marker) pairs: a torch file whose checkpoint dict holds an Opener, one shaped
    as a BenchMARL v1 export, and a plain pickle (no zip) of one."""
    made = []
    for name, payload in (
            ("torch", lambda m: {"format": "mjcorridor-checkpoint", "version": 2,
                                 "kind": "policy", "model": Opener(m)}),
            ("benchmarl", lambda m: {"format": "mjcorridor-benchmarl-policy-v1",
                                     "algorithm_config": Opener(m)})):
        marker = folder / f"{name}.marker"
        path = folder / f"{name}.pt"
        torch.save(payload(marker), path)
        made.append((path, marker))
    marker = folder / "plain.marker"
    path = folder / "plain.pt"
    path.write_bytes(pickle.dumps({"model": Opener(marker)}))
    made.append((path, marker))
    return made


def test_the_hostile_files_do_run_code_when_unpickled(tmp_path):
    """The files below are what they claim: torch.load without weights_only runs them."""
    for path, marker in hostile_files(tmp_path):
        if path.name == "plain.pt":
            pickle.loads(path.read_bytes())
        else:
            torch.load(path, weights_only=False)
        assert marker.exists(), path


def one_line(err: BaseException) -> str:
    message = str(err)
    assert message and "\n" not in message, message
    return message


def test_the_checkpoint_loaders_refuse_hostile_files_without_running_them(tmp_path):
    for path, marker in hostile_files(tmp_path):
        for load in (load_checkpoint, load_policy, mjc.load_policy,
                     lambda p: export_policy(p, tmp_path / "out.pt")):
            with pytest.raises(NotACheckpoint) as err:
                load(path)
            assert one_line(err.value).startswith(f"{path} is not a mjcorridor checkpoint")
        assert not marker.exists(), path
        assert not (tmp_path / "out.pt").exists()


def run_cli(main, argv, capsys) -> str:
    """The one ``error:`` line a command prints (exit status 2) for argv."""
    with pytest.raises(SystemExit) as stop:
        cli.run(main, argv)
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err, err
    return err


def test_every_command_taking_a_policy_refuses_hostile_files_in_one_line(tmp_path, capsys):
    out = tmp_path / "out"
    for path, marker in hostile_files(tmp_path):
        folder = tmp_path / f"policies-{path.stem}"
        folder.mkdir()
        (folder / "transrl-4.pt").write_bytes(path.read_bytes())
        commands = [
            (render_rollout.main, ["--policy", str(path), "--out", str(out / "r.mp4"),
                                   "--quiet"], path),
            (demo.main, ["--policy", str(path), "--no-video", "--episodes", "1"], path),
            (compare_modes.main, ["--policy", str(path), "--episodes", "1", "--out",
                                  str(out / "compare")], path),
            (capacity.main, ["--policies", str(path), "--workers", "1", "--out",
                             str(out / "capacity")], path),
            (arrival_cli.main, ["--figures", "htransrl", "--models", "TransRL-4",
                                "--policies", str(folder), "--workers", "1", "--out",
                                str(out / "arrival")], folder / "transrl-4.pt"),
        ]
        for main, argv, named in commands:
            assert f"{named} is not a mjcorridor checkpoint" in run_cli(main, argv, capsys)
        assert not marker.exists(), path
        assert not (out / "r.mp4").exists()


def hostile_benchmarl_checkpoint(folder: Path) -> tuple[Path, Path]:
    """A BenchMARL checkpoint (weights-only itself) in a run folder whose config.pkl, which
    BenchMARL unpickles to reload it, creates a marker."""
    marker = folder / "run.marker"
    (folder / "run" / "checkpoints").mkdir(parents=True)
    (folder / "run" / "config.pkl").write_bytes(pickle.dumps(Opener(marker)))
    path = folder / "run" / "checkpoints" / "checkpoint_400.pt"
    torch.save({"state": {"total_frames": 400}, "loss_agents": {}}, path)
    return path, marker


def test_the_benchmarl_loaders_refuse_hostile_files_without_running_them(tmp_path, capsys):
    benchmarl = pytest.importorskip("mjcorridor.training.benchmarl", exc_type=ImportError)
    for path, marker in [*hostile_files(tmp_path), hostile_benchmarl_checkpoint(tmp_path)]:
        for load in (benchmarl.load_policy,
                     lambda p: benchmarl.convert(p, tmp_path / "out.pt")):
            with pytest.raises(ValueError) as err:
                load(path)
            assert one_line(err.value).startswith(str(path))
        for main, argv in ((benchmarl.fig6_main, [f"X={path}", "--episodes", "1", "--out",
                                                  str(tmp_path / "fig6")]),
                           (benchmarl.export_main, [str(path), str(tmp_path / "out.pt")])):
            assert str(path) in run_cli(main, argv, capsys)
        assert not marker.exists(), path
        assert not (tmp_path / "out.pt").exists() and not (tmp_path / "fig6.csv").exists()
    random_bytes = tmp_path / "random.pt"
    for seed in range(100):
        random_bytes.write_bytes(np.random.default_rng(seed).bytes(4096) if seed % 2
                                 else random_zip(seed))
        with pytest.raises(ValueError) as err:
            benchmarl.load_policy(random_bytes)
        assert one_line(err.value).startswith(f"{random_bytes} is not a BenchMARL policy")


def random_zip(seed: int) -> bytes:
    """A valid zip container laid out as a torch file, its pickle random bytes."""
    rng = np.random.default_rng(seed)
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        archive.writestr("archive/data.pkl", rng.bytes(int(rng.integers(1, 4096))))
        archive.writestr("archive/byteorder", "little")
        archive.writestr("archive/version", "3\n")
    return buffer.getvalue()


def refused(path: Path) -> str:
    with pytest.raises(NotACheckpoint) as err:
        load_policy(path)
    return one_line(err.value)


@pytest.mark.parametrize("kind", ["bytes", "zip"])
def test_random_files_are_refused_in_one_line(tmp_path, kind):
    """300 seeded random files each (9 of the first 200 random 4096-byte files were an
    IndexError from torch's weights-only unpickler)."""
    path = tmp_path / "random.pt"
    for seed in range(300):
        path.write_bytes(np.random.default_rng(seed).bytes(4096) if kind == "bytes"
                         else random_zip(seed))
        assert refused(path).startswith(f"{path} is not a mjcorridor checkpoint"), seed


def test_render_rollout_refuses_random_bytes_in_one_line(tmp_path, capsys):
    path = tmp_path / "random.pt"
    path.write_bytes(np.random.default_rng(17).bytes(4096))    # was IndexError: pop from ...
    line = run_cli(render_rollout.main, ["--policy", str(path), "--out",
                                         str(tmp_path / "r.mp4"), "--quiet"], capsys)
    assert "is not a mjcorridor checkpoint" in line


def test_truncated_checkpoints_are_refused_in_one_line(tmp_path):
    data = SHIPPED.read_bytes()
    path = tmp_path / "truncated.pt"
    for end in np.unique(np.linspace(0, len(data) - 1, 300).astype(int)):
        path.write_bytes(data[:end])
        refused(path)


def same(a, b) -> bool:
    """Nested checkpoint contents equal, tensors element for element."""
    if isinstance(a, torch.Tensor):
        return isinstance(b, torch.Tensor) and a.dtype == b.dtype and torch.equal(a, b)
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple):
        return type(a) is type(b) and len(a) == len(b) and all(map(same, a, b))
    return a == b


def central_entries(data: bytes) -> dict[str, range]:
    """The bytes of each record's entry in a zip's central directory, by record name."""
    entries, at = {}, data.rindex(b"PK\x05\x06")
    at = int.from_bytes(data[at + 16:at + 20], "little")        # the directory's offset
    while data[at:at + 4] == b"PK\x01\x02":
        sizes = [int.from_bytes(data[at + i:at + i + 2], "little") for i in (28, 30, 32)]
        end = at + 46 + sum(sizes)
        entries[data[at + 46:at + 46 + sizes[0]].decode()] = range(at, end)
        at = end
    return entries


def test_a_flipped_byte_is_refused_or_changes_nothing(tmp_path):
    """One flipped byte (every byte of the headers and directory entries of the pickle and
    of one tensor record, the directory's end, and 300 offsets through the file) is refused
    in one line, or the file loads exactly as before (a flip in bytes that nobody reads):
    never one weight changed in silence (a flip in the data was, and so was one in a
    record's directory attributes, which torch then read as an empty folder)."""
    data = SHIPPED.read_bytes()
    original = load_checkpoint(SHIPPED)
    with zipfile.ZipFile(SHIPPED) as archive:
        records = {r.filename.rsplit("/", 1)[-1]: r for r in archive.infolist()}
    entries = {k.rsplit("/", 1)[-1]: v for k, v in central_entries(data).items()}
    offsets = {*np.linspace(0, len(data) - 1, 300).astype(int).tolist(),
               *range(data.rindex(b"PK\x05\x06") - 100, len(data))}
    for name in ("data.pkl", "1"):
        header = records[name].header_offset
        offsets |= {*entries[name], *range(header, header + 100)}
    path = tmp_path / "flipped.pt"
    count = 0
    for offset in sorted(offsets):
        flipped = bytearray(data)
        flipped[offset] ^= 0x10
        path.write_bytes(bytes(flipped))
        try:
            loaded = load_checkpoint(path)
        except NotACheckpoint as err:
            one_line(err)
            count += 1
            continue
        assert same(loaded, original), f"a flip at byte {offset} changed what loads"
    assert count > len(offsets) // 2
