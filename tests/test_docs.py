"""The README and the documentation site: every code block runs (at small sizes) or says why not,
nothing tracked is modified by running them, and ``mkdocs build --strict`` passes.

Blocks run in a copy of the working tree (its tracked files, committed there as a fresh git
repository with the project's .gitignore), so ``git status --porcelain`` of the copy afterwards
shows anything a documented command wrote outside the git-ignored ``out/`` and ``runs/``.
Python blocks of one page run in order in one fresh interpreter (a reader's session); bash
blocks run line by line. ``SHRINK`` is the documented per-block size override: each entry's
text must occur in its page (a stale entry fails), and is replaced before the block runs.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

import mjcorridor

ROOT = Path(__file__).resolve().parents[1]
PAGES = sorted([ROOT / "README.md", *(ROOT / "docs").rglob("*.md")])
FENCE = re.compile(r"(?P<before>(?:<!-- no-test: (?P<why>[^>]*?) -->\n\n)?)```(?P<lang>\w*)\n"
                   r"(?P<code>.*?)^```$", re.DOTALL | re.MULTILINE)
RUN = {"python", "bash"}
SHOWN = {"text", ""}   # output and layout listings: shown, never run

# page -> [(text in the page, what runs instead)]: the sizes shrunk for the suite.
SHRINK = {
    "README.md": [("episodes=200, test=True)", "episodes=2, test=True)")],
    "docs/getting-started.md": [("--episodes 500 --video out/demo.mp4",
                                 "--episodes 4 --video out/demo.mp4 --size 64x48"),
                                ("episodes=100)", "episodes=2)")],
    "docs/concepts/obstacles.md": [("num_uavs=12, episodes=20)", "num_uavs=12, episodes=2)")],
    "docs/concepts/traffic.md": [("horizon=800)", "horizon=40)"),
                                 ("warmup=150, cooldown=300)", "warmup=5, cooldown=10)"),
                                 ("--max-steps 300 --out out/flow.mp4",
                                  "--max-steps 3 --size 64x48 --out out/flow.mp4")],
    "docs/concepts/networks.md": [("episodes=300)", "episodes=2)"),
                                  ("--size 1280x720 --color-by path",
                                   "--size 64x48 --color-by path")],
    "docs/howto/evaluate.md": [
        ("episodes=200, seed=0, test=True)",
         "episodes=2, seed=0, test=True)"),
                               ("episodes=50, seed=0)", "episodes=2, seed=0)"),
                               ("--episodes 200 --out out/fig6\n", "--episodes 2 --out out/fig6\n"),
                               ("--episodes 500 --out", "--episodes 2 --out"),
                               ("--episodes 200 --out out/fig6-mine",
                                "--episodes 2 --out out/fig6-mine"),
                               ("--uavs 5 --episodes 200 --no-progress",
                                "--uavs 5 --episodes 2 --no-progress"),
                               ("--uavs 12 --episodes 50 --no-progress",
                                "--uavs 12 --episodes 2 --no-progress"),
                               ("--episodes 100 --no-video", "--episodes 2 --no-video")],
    "docs/howto/train.md": [("--max-minutes 2 --out runs/try\n",
                             "--total-steps 512 --num-worlds 4 --out runs/try\n"),
                            ("--max-minutes 2 --out runs/try-sync",
                             "--total-steps 512 --num-worlds 4 --out runs/try-sync")],
    "docs/howto/compare-modes.md": [("--episodes 200 --out", "--episodes 2 --num-worlds 2 --out"),
                                    ("--episodes 100 --scenario", "--episodes 2 --scenario")],
    "docs/howto/watch.md": [
        ("--size 1280x720 --out out/cttc-physics.mp4",
         "--size 64x48 --max-steps 3 --out out/cttc-physics.mp4"),
        ("--uavs 7 --out out/cttc.mp4",
         "--uavs 3 --size 64x48 --max-steps 3 --out out/cttc.mp4"),
                            ("--camera tracking --out out/quadrotors.mp4",
                             "--camera tracking --size 64x48 --max-steps 3 "
                             "--out out/quadrotors.mp4")],
    "docs/howto/quadrotors.md": [("--size 1280x720 --out out/quadrotors.mp4",
                                  "--size 64x48 --max-steps 3 --out out/quadrotors.mp4"),
                                 ("--max-minutes 15", "--max-minutes 0.05"),
                                 # the shrunk run ends before its first validation: no best.pt
                                 ("checkpoints/best.pt", "checkpoints/final.pt"),
                                 ("--episodes 1000 --num-worlds 200",
                                  "--episodes 2 --num-worlds 2")],
    "docs/howto/other-libraries.md": [
        ("TIMESTEPS, EPISODES = 100_000, 100",
         "TIMESTEPS, EPISODES = 256, 2"),
                                      ("n_steps=256, batch_size=256", "n_steps=16, batch_size=80"),
                                      ("env.rollout(300,", "env.rollout(5,")],
    "docs/results/networks.md": [("--figures networks --out out/networks",
                                  "--figures networks --models scripted --episodes 1 "
                                  "--out out/networks")],
    "docs/results/obstacles.md": [("--figures htransrl --out out/htransrl",
                                   "--figures htransrl --models scripted --episodes 1 "
                                   "--out out/htransrl"),
                                  ("episodes=2000, seed=0", "episodes=2, seed=0"),
                                  ("--size 1280x720 \\\n    --out out/htransrl-l21-36.mp4",
                                   "--size 64x48 --max-steps 3 \\\n    "
                                   "--out out/htransrl-l21-36.mp4")],
    "docs/results/modes.md": [("--episodes 100 --scenario", "--episodes 2 --scenario")],
    "docs/results/baselines.md": [("--episodes 2000", "--episodes 2")],
    "docs/howto/capacity.md": [("--policies scripted --out out/capacity",
                                "--policies scripted --rates 0.1 --worlds 2 --horizon 40 "
                                "--warmup 5 --cooldown 10 --out out/capacity")],
}


def blocks(page: Path) -> list[dict]:
    """The fenced blocks of a page: language, code, and the no-test reason before it, if any."""
    return [m.groupdict() for m in FENCE.finditer(page.read_text())]


def rel(page: Path) -> str:
    return page.relative_to(ROOT).as_posix()


def test_every_block_has_a_language_and_either_runs_or_says_why_not():
    for page in PAGES:
        for b in blocks(page):
            assert b["lang"] in RUN | SHOWN, f"{rel(page)}: a ```{b['lang']} block"
            if b["why"] is not None:
                assert b["lang"] in RUN and b["why"].strip(), f"{rel(page)}: empty no-test"


def test_every_shrink_entry_still_matches_its_page():
    for name, pairs in SHRINK.items():
        text = (ROOT / name).read_text()
        for old, _ in pairs:
            assert old in text, f"{name}: SHRINK entry {old!r} no longer in the page"


def test_the_readme_is_a_front_door_and_links_every_page():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 250
    pages = [*(ROOT / "docs").glob("concepts/*.md"), *(ROOT / "docs").glob("howto/*.md"),
             *(ROOT / "docs").glob("reference/*.md"), ROOT / "docs" / "getting-started.md",
             ROOT / "docs" / "results" / "index.md", ROOT / "docs" / "design.md"]
    for page in pages:
        assert f"]({page.relative_to(ROOT).as_posix()})" in text, f"README: no link to {page}"
    for target in re.findall(r"\]\(([^)#]+)\)", text):
        assert (ROOT / target).exists(), f"README links {target}, which is missing"
    assert ".venv/bin/python" in text and "source .venv/bin/activate" in text


def test_the_api_reference_lists_every_public_name():
    text = (ROOT / "docs" / "reference" / "api.md").read_text()
    for name in mjcorridor.__all__:
        assert f"::: mjcorridor.{name}\n" in text or f"`mjc.{name}`" in text, name


def _copy_of_the_tree(dest: Path) -> Path:
    tracked = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True,
                             check=True).stdout.decode().split("\0")
    for name in filter(None, tracked):
        src = ROOT / name
        if src.is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / name)
    for name in ("README.md", "mkdocs.yml", "tests/test_docs.py", *(
            p.relative_to(ROOT).as_posix() for p in (ROOT / "docs").rglob("*") if p.is_file())):
        (dest / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / name, dest / name)
    git = ["git", "-c", "user.name=t", "-c", "user.email=t@t", "-c", "commit.gpgsign=false"]
    subprocess.run(["git", "init", "-q"], cwd=dest, check=True)
    subprocess.run(["git", "add", "-A"], cwd=dest, check=True)
    subprocess.run([*git, "commit", "-q", "-m", "copy"], cwd=dest, check=True)
    return dest


def _env() -> dict:
    venv_bin = str(Path(sys.executable).parent)
    return {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
            "PATH": venv_bin + os.pathsep + os.environ["PATH"]}


def _shrunk(name: str, code: str) -> str:
    for old, new in SHRINK.get(name, []):
        code = code.replace(old, new)
    return code


def _bash_lines(code: str) -> list[str]:
    joined = re.sub(r"\\\n\s*", " ", code)
    lines = [line.split("  #")[0].strip() for line in joined.splitlines()]
    return [line for line in lines if line and not line.startswith("#")]


def _run_page(page: Path, copy: Path) -> list[str]:
    """Run a page's blocks in order in `copy` (its python blocks as one program, then each
    bash line); the failures, one message each."""
    name = rel(page)
    failures = []
    runnable = [b for b in blocks(page) if b["lang"] in RUN and b["why"] is None]
    python = "\n".join(_shrunk(name, b["code"]) for b in runnable if b["lang"] == "python")
    if python:
        out = subprocess.run([sys.executable, "-c", python], cwd=copy, env=_env(),
                             capture_output=True, text=True, timeout=600)
        if out.returncode:
            failures.append(f"{name} (python): {out.stderr.strip()[-800:]}")
    for b in runnable:
        if b["lang"] != "bash":
            continue
        for line in _bash_lines(_shrunk(name, b["code"])):
            line = re.sub(r"^nice -n \d+ ", "", line)
            out = subprocess.run(["bash", "-c", line], cwd=copy, env=_env(),
                                 capture_output=True, text=True, timeout=600)
            if out.returncode:
                failures.append(f"{name}: {line}\n{out.stderr.strip()[-800:]}")
    return failures


@pytest.mark.slow
def test_every_runnable_block_runs_and_leaves_the_tracked_files_alone(tmp_path):
    """Pages run three at a time (a page's own blocks in order: later ones may read what
    earlier ones wrote)."""
    copy = _copy_of_the_tree(tmp_path / "repo")
    with ThreadPoolExecutor(3) as pool:   # a command's start waits on the disk, not the CPU
        failures = [f for page in pool.map(lambda p: _run_page(p, copy), PAGES) for f in page]
    status = subprocess.run(["git", "status", "--porcelain"], cwd=copy, capture_output=True,
                            text=True, check=True).stdout
    assert not failures, "\n\n".join(failures)
    assert status == "", f"the documented commands changed or left files:\n{status}"


@pytest.mark.slow
def test_the_site_builds_strict_offline(tmp_path):
    out = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-q",
                          "-d", str(tmp_path / "site")], cwd=ROOT, env=_env(),
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    cli = (tmp_path / "site" / "reference" / "cli" / "index.html").read_text()
    for command in ("eval.demo", "train.transrl", "mjcorridor.scene build", "eval.capacity"):
        assert f"python -m {command}" in cli
    api = (tmp_path / "site" / "reference" / "api" / "index.html").read_text()
    assert "CorridorBatch" in api and "load_policy" in api
