"""Training runs are safe to stop and to repeat (train/transrl.py, train/logs.py): --out
holds one run, SIGINT / SIGTERM stop after a whole update with final.pt and fig3.png, a
resumed run continues progress.csv without duplicates, the printed time split stays within
0..100%; and the files a project has (version, LICENSE, CITATION.cff, CHANGELOG.md, run.sh's
install lines)."""

import csv
import dataclasses
import os
import re
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path
from types import SimpleNamespace

import pytest

import mjcorridor
from mjcorridor.training.logs import expected_end, summary
from mjcorridor.training.options import Args, check_args, parse_args
from mjcorridor.training.transrl import cli_main, main
from mjcorridor.transrl import load_checkpoint

ROOT = Path(__file__).resolve().parents[1]
STEPS = 4 * 16  # env steps of one update of the tiny runs


def tiny(out: Path, **kw) -> Args:
    base = dict(corridors=1, num_worlds=4, num_uavs=3, rollout_steps=16, epochs=1,
                minibatch_size=64, total_steps=2 * STEPS, out=str(out), checkpoint_every=0,
                validate_every=0, progress=False, tensorboard=False, seed=3, sync=True)
    base.update(kw)
    return Args(**base)


def updates(out: Path) -> list[int]:
    with (out / "progress.csv").open() as f:
        return [int(r["update"]) for r in csv.DictReader(f)]


def contents(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


# ---------------------------------------------------------------------- --out holds one run
def test_a_folder_holding_a_run_is_refused_without_resume_or_overwrite(tmp_path):
    out = tmp_path / "run"
    main(tiny(out, validate_every=1, validate_episodes=2))
    before = contents(out)
    assert "checkpoints/best.pt" in before
    with pytest.raises(ValueError, match="holds an earlier run .*progress.csv.*--resume "
                                         f"{out}/checkpoints/final.pt.*--overwrite") as err:
        main(tiny(out))
    assert "\n" not in str(err.value)
    assert contents(out) == before                      # nothing lost, nothing added
    with pytest.raises(ValueError, match="--overwrite and --resume exclude each other"):
        check_args(tiny(out, overwrite=True, resume=str(out / "checkpoints" / "final.pt")))


def test_overwrite_replaces_the_run_and_keeps_other_files(tmp_path):
    out = tmp_path / "run"
    main(tiny(out, total_steps=3 * STEPS, validate_every=1, validate_episodes=2))
    (out / "notes.txt").write_text("mine")
    main(tiny(out, overwrite=True))
    assert updates(out) == [1, 2]                        # not 1, 2, 3, 1, 2
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ["final.pt"]  # no best.pt
    assert load_checkpoint(out / "checkpoints" / "final.pt")["counters"]["updates"] == 2
    assert (out / "notes.txt").read_text() == "mine"


def test_a_folder_without_a_run_is_taken(tmp_path):
    out = tmp_path / "run"
    (out / "checkpoints").mkdir(parents=True)            # empty: what a failed start leaves
    (out / "train.log").write_text("a sweep's console log\n")
    main(tiny(out))
    assert updates(out) == [1, 2] and (out / "train.log").exists()
    with pytest.raises(ValueError, match="is a file, not a folder"):
        main(tiny(out / "train.log"))


# ---------------------------------------------------------------------- resuming in place
def test_a_sweep_run_killed_before_its_first_checkpoint_starts_again(tmp_path):
    """A sweep's task finds a progress.csv but no checkpoint: it starts the run afresh (and
    keeps the task's train.log) rather than being refused as a reused --out."""
    from mjcorridor.training.sweep import train_run
    out = tmp_path / "run"
    out.mkdir()
    (out / "progress.csv").write_text("update,global_step\n1,64\n")
    (out / "train.log").write_text("the killed start\n")
    result = train_run(tiny(out), eval_episodes=0)
    assert result["steps"] == 2 * STEPS and updates(out) == [1, 2]
    assert (out / "train.log").read_text().startswith("the killed start\n")


def test_resume_in_its_own_folder_continues_progress_without_duplicate_rows(tmp_path,
                                                                             capsys):
    out = tmp_path / "run"
    main(tiny(out, total_steps=4 * STEPS, checkpoint_every=2, tensorboard=True))
    assert updates(out) == [1, 2, 3, 4]
    capsys.readouterr()
    resumed = main(tiny(out, total_steps=5 * STEPS,
                        resume=str(out / "checkpoints" / "update_000002.pt"), tensorboard=True))
    assert resumed["updates"] == 5 and updates(out) == [1, 2, 3, 4, 5]
    assert "its 2 later rows were dropped" in capsys.readouterr().out
    steps = [int(r["global_step"]) for r in csv.DictReader((out / "progress.csv").open())]
    assert steps == [STEPS * u for u in range(1, 6)]


def test_resume_without_total_steps_keeps_the_checkpoints_and_with_it_takes_the_given(
        tmp_path):
    out = tmp_path / "run"
    main(tiny(out, total_steps=3 * STEPS, checkpoint_every=1))
    first = str(out / "checkpoints" / "update_000001.pt")
    common = ["--resume", first, "--no-progress", "--no-tensorboard", "--max-minutes", "2"]
    kept = cli_main([*common, "--out", str(tmp_path / "kept")])
    assert kept["updates"] == 3 and kept["global_step"] == 3 * STEPS
    assert load_checkpoint(kept["checkpoint"])["args"]["total_steps"] == 3 * STEPS
    longer = cli_main([*common, "--out", str(tmp_path / "longer"), "--total-steps",
                       str(4 * STEPS)])
    assert longer["updates"] == 4
    assert parse_args([]).total_steps is None          # a new run's: DEFAULT_TOTAL_STEPS
    assert "the checkpoint's own with --resume" in dict(
        (f.name, f.metadata["help"]) for f in dataclasses.fields(Args))["total_steps"]


def test_a_run_with_nothing_left_to_do_prints_no_nan(tmp_path, capsys):
    out = tmp_path / "run"
    first = main(tiny(out))
    capsys.readouterr()
    again = main(tiny(out, resume=first["checkpoint"]))   # already at --total-steps
    printed = capsys.readouterr().out
    assert again["updates"] == 2 and updates(out) == [1, 2]
    assert "benchmark: no update ran in this process" in printed
    assert "nan" not in printed


# ---------------------------------------------------------------------- SIGINT / SIGTERM
def start(out: Path, *options: str, session: bool = False) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "train.transrl", "--corridors", "1", "--num-worlds", "4",
           "--num-uavs", "3", "--rollout-steps", "16", "--minibatch-size", "64", "--epochs", "1",
           "--total-steps", "100000000", "--validate-every", "0", "--checkpoint-every", "0",
           "--no-progress", "--no-tensorboard", "--out", str(out), *options]
    return subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=session)


def stop_after_a_row(proc: subprocess.Popen, out: Path, send) -> tuple[str, str]:
    """Wait for progress.csv's first row, `send()` the signal, wait for the process."""
    try:
        deadline = time.monotonic() + 120
        while not (out / "progress.csv").exists() or len(updates(out)) < 1:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline
            time.sleep(0.1)
        send()
        return proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def assert_stopped_cleanly(proc, stdout: str, stderr: str, out: Path, name: str) -> int:
    """Exit 128 + the signal, one last line naming final.pt, which holds every logged
    update; fig3.png drawn. Returns the updates done."""
    number = getattr(signal, name)
    assert proc.returncode == 128 + number, stderr
    last = stderr.strip().splitlines()[-1]
    final = out / "checkpoints" / "final.pt"
    match = re.fullmatch(rf"stopped by {name} after update (\d+): the run is in {final}; "
                         rf"continue it with --resume {final}", last)
    assert match, last
    assert "Traceback" not in stderr and "expected end: " in stdout
    done = int(match.group(1))
    assert load_checkpoint(final)["counters"]["updates"] == done
    assert updates(out) == list(range(1, done + 1))
    assert (out / "fig3.png").stat().st_size > 0
    return done


def group_ends(pgid: int, within: float = 10.0) -> bool:
    """True once no process of the group is left (a resource tracker takes a moment)."""
    deadline = time.monotonic() + within
    while time.monotonic() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.1)
    return False


@pytest.mark.slow
def test_sigint_stops_a_sync_run_after_its_update_and_it_resumes_in_place(tmp_path):
    out = tmp_path / "run"
    proc = start(out, "--sync")
    stdout, stderr = stop_after_a_row(proc, out, lambda: proc.send_signal(signal.SIGINT))
    done = assert_stopped_cleanly(proc, stdout, stderr, out, "SIGINT")
    resumed = main(tiny(out, total_steps=(done + 2) * STEPS,
                        resume=str(out / "checkpoints" / "final.pt")))
    assert resumed["updates"] == done + 2 and updates(out) == list(range(1, done + 3))


@pytest.mark.slow
@pytest.mark.parametrize("parallel", ["actor", "data"])
def test_sigterm_to_the_process_group_stops_a_two_process_run_after_its_update(
        tmp_path, parallel):
    """As `timeout` or a batch system sends it: to the learner and its second process at
    once; the second process waits for the learner, which finishes its update with it."""
    out = tmp_path / "run"
    proc = start(out, "--parallel", parallel, session=True)
    stdout, stderr = stop_after_a_row(proc, out, lambda: os.killpg(proc.pid, signal.SIGTERM))
    done = assert_stopped_cleanly(proc, stdout, stderr, out, "SIGTERM")
    assert group_ends(proc.pid)  # nor the second process, nor a resource tracker
    ckpt = load_checkpoint(out / "checkpoints" / "final.pt")
    assert ("behaviour" if parallel == "actor" else "partner") in ckpt["env"]
    resumed = main(tiny(out, total_steps=(done + 1) * STEPS, sync=False, parallel=parallel,
                        resume=str(out / "checkpoints" / "final.pt")))
    assert resumed["updates"] == done + 1 and updates(out) == list(range(1, done + 2))


# ---------------------------------------------------------------------- printed lines
def fake_trainer(scheme: str, updates: int, **seconds) -> SimpleNamespace:
    time_split = dict.fromkeys(("collect_s", "update_s", "wait_s", "validate_s", "spent",
                                "wall"), 0.0)
    time_split.update(seconds)
    return SimpleNamespace(
        args=tiny(Path("unused")), time=time_split, updates=updates, transitions=10 * updates,
        global_step=updates * STEPS, scheme=scheme, best=-1.0,
        curriculum=SimpleNamespace(zeta=0.1, window=[]))


@pytest.mark.parametrize("scheme, seconds", [
    # the actor collected during a long validation too: its busy time exceeds the loop's
    ("actor", dict(collect_s=9.0, update_s=1.0, wait_s=0.5, validate_s=20.0, spent=1.5,
                   wall=21.5)),
    ("actor", dict(collect_s=2.0, update_s=1.0, wait_s=0.0, spent=1.0, wall=1.0)),  # jitter
    ("sync", dict(collect_s=1.0, update_s=1.0, spent=2.0, wall=2.0)),
    ("data", dict(collect_s=0.0, update_s=0.0, wait_s=0.0, spent=1e-9, wall=1e-9)),
])
def test_the_time_split_stays_within_0_and_100_percent(tmp_path, capsys, scheme, seconds):
    result = summary(fake_trainer(scheme, 3, **seconds), tmp_path / "final.pt", (0, 0))
    line = capsys.readouterr().out
    shares = [int(x) for x in re.search(r"collection (\d+)% / update (\d+)% / waiting (\d+)%",
                                        line).groups()]
    assert all(0 <= s <= 100 for s in shares) and "nan" not in line
    for key in ("collect_fraction", "update_fraction", "wait_fraction"):
        assert 0.0 <= result[key] <= 1.0
    if scheme == "actor":  # the actor's busy share is of the loop's whole time
        assert result["collect_fraction"] == pytest.approx(
            min(seconds["collect_s"] / seconds["wall"], 1.0))


def test_a_process_without_updates_prints_no_split_and_no_nan(tmp_path, capsys):
    summary(fake_trainer("actor", 5), tmp_path / "final.pt", (5, 50))
    line = capsys.readouterr().out
    assert line.startswith("benchmark: no update ran in this process (update 5")
    assert "nan" not in line and "%" not in line


def test_expected_end_takes_the_earlier_of_the_steps_and_the_time_budget():
    now = time.mktime((2026, 3, 1, 12, 0, 0, 0, 0, -1))
    # 100 steps/s, 360,000 steps left: one hour
    assert expected_end(10.0, 1000, 360_000, None, now) == (
        "expected end: 2026-03-01 13:00 (in 1:00:00; 100 env steps/s so far)")
    assert expected_end(10.0, 1000, 360_000, 90.0, now) == (
        "expected end: 2026-03-01 12:01 (in 0:01:30; --max-minutes)")
    assert expected_end(10.0, 1000, -64, None, now).endswith("(in 0:00:00; 100 env steps/s "
                                                             "so far)")
    assert expected_end(0.0, 0, 100, None, now) == ("expected end: unknown (no env step "
                                                    "timed yet)")


# ---------------------------------------------------------------------- the project's files
def pyproject() -> dict:
    with (ROOT / "pyproject.toml").open("rb") as f:
        return tomllib.load(f)


def test_the_version_is_pyprojects():
    assert mjcorridor.__version__ == pyproject()["project"]["version"]


def test_the_license_is_mit_as_pyproject_says():
    assert pyproject()["project"]["license"] == {"text": "MIT"}
    text = (ROOT / "LICENSE").read_text()
    assert text.startswith("MIT License\n\nCopyright (c) 2026 the mjcorridor authors\n")
    assert "Permission is hereby granted, free of charge" in text


SEEN_DOIS = ["10.1109/TMC.2025.3532204"]
"""The DOIs the project's sources show: HTransRL's (the shared reference notes on it). The
TransRL paper's text shows none."""


def test_citation_cff_cites_this_release_and_both_papers_with_no_unseen_doi():
    yaml = pytest.importorskip("yaml")
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert cff["cff-version"] == "1.2.0" and cff["type"] == "software"
    assert cff["version"] == pyproject()["project"]["version"] and cff["license"] == "MIT"
    assert all(key in cff for key in ("message", "title", "authors"))
    titles = [" ".join(ref["title"].split()) for ref in cff["references"]]
    assert titles == ["Transformer-based Multi-agent Reinforcement Learning for Multiple "
                      "Unmanned Aerial Vehicle Coordination in Air Corridors",
                      "Hybrid Transformer Based Multi-Agent Reinforcement Learning for Multiple "
                      "Unpiloted Aerial Vehicle Coordination in Air Corridors"]
    assert all(ref["authors"] and ref["type"] for ref in cff["references"])
    dois = [ref["doi"] for ref in cff["references"] if "doi" in ref]
    assert dois == SEEN_DOIS and "doi" not in cff  # no DOI that the sources do not show


def test_the_changelog_has_an_unreleased_section_above_this_release():
    changelog = (ROOT / "CHANGELOG.md").read_text()
    version = pyproject()["project"]["version"]
    assert "keepachangelog.com" in changelog
    headings = re.findall(r"^## \[([^\]]+)\]", changelog, re.M)
    assert headings[:2] == ["Unreleased", version]


# ---------------------------------------------------------------------- run.sh
def fake_tools(bin_dir: Path, log: Path, torch_importable: bool) -> None:
    """Stand-ins for python (a venv's), dpkg, apt-get and id: each call is logged, nothing
    is installed."""
    bin_dir.mkdir(parents=True, exist_ok=True)
    tools = {
        "python": f'echo "python $*" >> {log}\n'
                  + ('' if torch_importable else
                     '[ "$1 $2" = "-c import torch" ] && exit 1\n') + "exit 0\n",
        "dpkg": f'echo "dpkg $*" >> {log}\nexit 1\n',
        "apt-get": f'echo "apt-get $*" >> {log}\n',
        "id": "echo 0\n",
    }
    for name, body in tools.items():
        (bin_dir / name).write_text("#!/bin/sh\n" + body)
        (bin_dir / name).chmod(0o755)


def run_sh(tmp_path: Path, venv: Path, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "MJC_VENV": str(venv),
           "PATH": f"{tmp_path / 'bin'}:{os.environ['PATH']}"}
    return subprocess.run(["bash", str(ROOT / "run.sh"), *args], env=env, cwd=ROOT,
                          capture_output=True, text=True, timeout=60)


def test_run_sh_says_what_it_installs_only_when_it_installs(tmp_path):
    log, venv = tmp_path / "log", tmp_path / "venv"
    fake_tools(tmp_path / "bin", log, torch_importable=False)
    fake_tools(venv / "bin", log, torch_importable=False)
    first = run_sh(tmp_path, venv, "demo", "--help")
    assert first.returncode == 0, first.stderr
    lines = first.stderr.strip().splitlines()
    assert [line.split(":")[0] for line in lines] == ["run.sh"] * 3
    assert "headless GL" in lines[0] and "torch 2.13.0" in lines[1]
    assert "mjcorridor[dev]" in lines[2]
    assert all(re.search(r"about .*minute", line) for line in lines)
    assert "apt-get" in log.read_text() and "pip install -q torch==2.13.0" in log.read_text()
    fake_tools(tmp_path / "bin", log, torch_importable=True)  # now all is there
    fake_tools(venv / "bin", log, torch_importable=True)
    (tmp_path / "bin" / "dpkg").write_text("#!/bin/sh\nexit 0\n")
    again = run_sh(tmp_path, venv, "demo", "--help")
    assert again.returncode == 0 and again.stderr == ""
