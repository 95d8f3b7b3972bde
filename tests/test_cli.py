"""Every command-line tool: a bad argument or input is one ``error: ...`` line on stderr and
exit status 2, never a traceback. Each case runs the tool in its own process (as a user
would); the cases run in parallel, once per module."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow           # one process per case: about 15 s in all

ROOT = Path(__file__).resolve().parents[1]
TIMEOUT_S = 120


def module(name: str, *args: str) -> list[str]:
    return [sys.executable, "-m", name, *args]


def script(path: str, *args: str) -> list[str]:
    return [sys.executable, str(ROOT / path), *args]


RENDER = "eval/render_rollout.py"
# {case: argv}; in the argv, TMP stands for a folder holding truncated.pt (the first 100
# bytes of a shipped checkpoint) and not_xml.xml (plain text)
CASES = {
    "demo --uavs 0": module("eval.demo", "--uavs", "0", "--no-video"),
    "demo truncated --policy": module("eval.demo", "--policy", "TMP/truncated.pt",
                                      "--no-video"),
    "render_rollout.py --route cxq": script(RENDER, "--route", "cxq", "--out", "TMP/a.mp4"),
    "render_rollout.py truncated --policy": script(RENDER, "--policy", "TMP/truncated.pt",
                                                   "--out", "TMP/b.mp4"),
    "render_rollout.py --size 12": script(RENDER, "--size", "12", "--out", "TMP/c.mp4"),
    "render_rollout.py --out unwritable": script(RENDER, "--out", "/proc/x.mp4"),
    "render_rollout.py --out not an mp4": script(RENDER, "--out", "TMP/c.gif"),
    "render_rollout.py --rate without poisson": script(RENDER, "--rate", "0.5", "--out",
                                                       "TMP/d.mp4"),
    "demo --video a folder": module("eval.demo", "--video", "TMP"),
    "arrival --figures 9": module("eval.arrival", "--figures", "9", "--out", "TMP/arrival"),
    "arrival --episodes 0": module("eval.arrival", "--episodes", "0", "--out", "TMP/arrival"),
    "arrival --models TransRL-9": module("eval.arrival", "--models", "TransRL-9", "--out",
                                         "TMP/arrival"),
    "compare_modes --episodes 0": module("eval.compare_modes", "--episodes", "0", "--out",
                                         "TMP/compare"),
    "compare_modes --route cxq": module("eval.compare_modes", "--route", "cxq", "--out",
                                        "TMP/compare"),
    "sweep --seeds": module("train.sweep", "--seeds", "--out", "TMP/sweep"),
    "sweep --corridors 0": module("train.sweep", "--corridors", "0", "--out", "TMP/sweep"),
    "scene build --route cxq": module("mjcorridor.scene", "build", "--route", "cxq", "--out",
                                      "TMP/scene.xml"),
    "scene check missing": module("mjcorridor.scene", "check", "TMP/missing.xml"),
    "scene check not XML": module("mjcorridor.scene", "check", "TMP/not_xml.xml"),
    "bench --mode warp": module("mjcorridor.bench", "--mode", "warp"),
    "bench --steps 0": module("mjcorridor.bench", "--steps", "0"),
    "transrl --corridors 0": module("train.transrl", "--corridors", "0", "--out",
                                    "TMP/transrl"),
    "transrl --lr x": module("train.transrl", "--lr", "x", "--out", "TMP/transrl"),
    "transrl --lr inf": module("train.transrl", "--lr", "inf", "--out", "TMP/transrl"),
    "transrl --sync --parallel data": module("train.transrl", "--sync", "--parallel", "data",
                                             "--out", "TMP/transrl"),
    "compare_modes --out a file": module("eval.compare_modes", "--out", "TMP/not_xml.xml"),
    "benchmarl fig6 no label": module("train.benchmarl", "fig6", "noequals"),
    "capacity --policies not a checkpoint": module("eval.capacity", "--policies",
                                                   "TMP/truncated.pt", "--out", "TMP/cap"),
    "sweep --seeds 0 0": module("train.sweep", "--seeds", "0", "0", "--out", "TMP/sweep"),
    "benchmarl fig6 not a policy": module("train.benchmarl", "fig6", "A=TMP/not_xml.xml"),
}


def run(command: list[str]) -> subprocess.CompletedProcess:
    env = {**os.environ, "MUJOCO_GL": "egl"}
    return subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=TIMEOUT_S)


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> dict[str, subprocess.CompletedProcess]:
    """Every case's finished process (run in parallel: each one spends ~2 s importing)."""
    tmp = tmp_path_factory.mktemp("cli")
    (tmp / "truncated.pt").write_bytes(
        (ROOT / "assets" / "policies" / "transrl-1.pt").read_bytes()[:100])
    (tmp / "not_xml.xml").write_text("this is not XML\n")
    commands = [[arg.replace("TMP", str(tmp)) for arg in argv] for argv in CASES.values()]
    with ThreadPoolExecutor(max_workers=4) as pool:
        return dict(zip(CASES, pool.map(run, commands), strict=True))


@pytest.mark.parametrize("case", CASES)
def test_bad_input_is_one_error_line_and_exit_status_2(results, case):
    result = results[case]
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert "Traceback" not in result.stdout + result.stderr, result.stderr
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("error: "), result.stderr
    assert result.returncode == 2, result.stderr


def test_bench_runs_both_modes():
    result = run(module("mjcorridor.bench", "--mode", "both", "--steps", "3", "--repeats", "1"))
    assert result.returncode == 0, result.stderr
    out = result.stdout.splitlines()
    kinematic = out.index(next(line for line in out if line.startswith("kinematic mode")))
    physics = out.index(next(line for line in out if line.startswith("physics mode")))
    def rows(lines: list[str]) -> list[list[str]]:
        """The table rows of lines: those ending in B, N and a rate."""
        return [line.split()[-3:] for line in lines
                if len(line.split()) >= 3 and all(t.replace(",", "").isdigit()
                                                  for t in line.split()[-3:])]
    kinematic_rows, physics_rows = rows(out[kinematic:physics]), rows(out[physics:])
    assert [r[:2] for r in kinematic_rows[:6]] == [["1", "5"], ["1", "10"], ["64", "5"],
                                                   ["64", "10"], ["256", "5"], ["256", "10"]]
    assert ["256", "5"] in [r[:2] for r in kinematic_rows[6:]]        # with obstacles
    assert [r[:2] for r in physics_rows[:4]] == [["1", "5"], ["1", "10"], ["64", "5"],
                                                 ["64", "10"]]
    assert kinematic < physics
    assert all(float(r[2].replace(",", "")) > 0 for r in kinematic_rows + physics_rows)


def test_benchmarl_help_explains_without_a_configuration():
    result = run(module("train.benchmarl", "--help"))
    assert result.returncode == 0 and "Traceback" not in result.stderr
    assert "python -m train.benchmarl fig6" in result.stdout


def test_output_into_a_closed_pipe_ends_quietly():
    """`python -m eval.demo ... | head -1`: the reader is gone before the table is written;
    the tool exits with 141 (128 + SIGPIPE) and no traceback, under cli.run (every command
    of the project)."""
    argv = module("eval.demo", "--episodes", "2", "--uavs", "2", "--no-video")
    child = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT)
    child.stdout.close()
    errors = child.stderr.read().decode()
    assert child.wait(TIMEOUT_S) == 141 and "Traceback" not in errors, errors


HELPS = [module(m, "--help") for m in (
    "eval.demo", "eval.arrival", "eval.capacity", "eval.compare_modes", "train.transrl",
    "train.sweep", "train.speed", "mjcorridor.bench", "mjcorridor.scene")] + [
    script(RENDER, "--help")]


def test_every_help_says_each_default_once():
    """An option's default appears once: not "(default: cttc) (default: None)" where the
    help already says it and the parser's default is None."""
    def run(argv):
        return subprocess.run(argv, capture_output=True, text=True, cwd=ROOT,
                              timeout=TIMEOUT_S)
    with ThreadPoolExecutor(4) as pool:
        done = list(pool.map(run, HELPS))
    doubled = re.compile(r"\(default:[^()]*(?:\([^()]*\)[^()]*)*\)\s*\(default:")
    for argv, result in zip(HELPS, done, strict=True):
        assert result.returncode == 0, (argv, result.stderr)
        text = " ".join(result.stdout.split())
        assert "(default: None)" not in text and not doubled.search(text), argv[-2]
