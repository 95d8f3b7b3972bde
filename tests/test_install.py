"""`pip install .` gives a working `mjcorridor` command from any directory, with the shipped
policies found by name, and installs no top-level `train` or `eval` package.

The slow tests build a wheel from a copy of the sources (the checkout stays as it was) and
install it, without dependencies, into a fresh venv of the base interpreter
(sys._base_executable). The dependencies (torch, mujoco, ...) come from this test venv: a
.pth file in the fresh venv names this venv's site-packages. A .pth line only adds a folder
to sys.path (the .pth files inside that folder are not run), so the editable install of
mjcorridor here (a meta path finder started by its own .pth file) stays off, and the fresh
venv imports mjcorridor from the wheel (checked: mjcorridor.__file__ lies in the fresh venv).
"""

from __future__ import annotations

import ast
import os
import shutil
import site
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TIMEOUT_S = 300
SOURCES = ("pyproject.toml", "README.md", "LICENSE", "mjcorridor", "assets/policies")
"""What the wheel is built from (pyproject.toml names the rest of the tree nowhere)."""


def test_the_wheel_lists_every_package_of_the_tree():
    """pyproject.toml lists the packages (one is the shipped policies' folder): a new
    subpackage missing from the list would be left out of the wheel."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    tree = {".".join(p.parent.relative_to(ROOT).parts)
            for p in (ROOT / "mjcorridor").rglob("__init__.py")}
    assert set(config["packages"]) == tree | {"mjcorridor._policies"}
    assert config["package-dir"]["mjcorridor._policies"] == "assets/policies"


def test_the_package_never_imports_the_scripts():
    """mjcorridor imports nothing from train/ or eval/ (they are not installed)."""
    found = []
    for path in (ROOT / "mjcorridor").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module or ""] if isinstance(node, ast.ImportFrom) and not node.level
                     else [])
            found += [f"{path.relative_to(ROOT)}: {n}" for n in names
                      if n.split(".")[0] in ("train", "eval")]
    assert found == []


@pytest.fixture(scope="module")
def venv(tmp_path_factory) -> Path:
    """A fresh venv holding the wheel of this checkout; returns its bin folder."""
    work = tmp_path_factory.mktemp("install")
    for name in SOURCES:
        source, target = ROOT / name, work / "src" / name
        if source.is_dir():
            shutil.copytree(source, target, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target)
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "--no-input"]
    run(pip + ["wheel", str(work / "src"), "--no-deps", "--no-build-isolation", "--no-index",
               "-w", str(work / "dist")], work)
    wheel, = (work / "dist").glob("mjcorridor-*.whl")
    env = work / "venv"
    run([sys._base_executable, "-m", "venv", "--without-pip", str(env)], work)
    python = env / "bin" / "python"
    # before the .pth below: pip sees no other mjcorridor (the editable one) to replace
    run(pip + ["--python", str(python), "install", "--no-deps", "--no-index", str(wheel)], work)
    purelib = run([str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                  work).stdout.strip()
    Path(purelib, "test-venv-dependencies.pth").write_text("\n".join(site.getsitepackages()))
    return env / "bin"


def run(argv: list[str], cwd: Path, check: bool = True) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    result = subprocess.run(argv, cwd=cwd, env={**env, "MUJOCO_GL": "egl"},
                            capture_output=True, text=True, timeout=TIMEOUT_S)
    if check:
        assert result.returncode == 0, (argv, result.stdout[-2000:], result.stderr[-3000:])
    return result


@pytest.fixture
def elsewhere(tmp_path) -> Path:
    """A working folder outside the checkout."""
    assert not tmp_path.is_relative_to(ROOT)
    return tmp_path


def rates(table: str) -> dict[str, float]:
    """{outcome: rate} from the rows of an outcome table."""
    rows = [line.strip("|").split("|") for line in table.splitlines() if line.startswith("| ")]
    return {name.strip(): float(value) for name, value, *_ in rows
            if name.strip() in ("arrival", "collision", "breach", "timeout")}


@pytest.mark.slow
def test_the_fresh_venv_runs_the_wheel_not_the_checkout(venv, elsewhere):
    code = ("import mjcorridor, mjcorridor.shipped as s; print(mjcorridor.__file__); "
            "print(s.policy_dir()); "
            "print(mjcorridor.load_policy('transrl-obstacles').layout['token_fields'][-1][0])")
    out = run([str(venv / "python"), "-c", code], elsewhere).stdout.splitlines()
    env = venv.parent.resolve()
    assert Path(out[0]).resolve().is_relative_to(env), out
    assert Path(out[1]).resolve().is_relative_to(env) and Path(out[1]).name == "_policies"
    assert out[2] == "type"        # the policy trained with obstacle tokens (their type flags)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["train", "eval"])
def test_no_top_level_train_or_eval_is_installed(venv, elsewhere, name):
    result = run([str(venv / "python"), "-c", f"import {name}"], elsewhere, check=False)
    assert result.returncode == 1 and f"No module named '{name}'" in result.stderr


@pytest.mark.slow
def test_demo_runs_from_any_directory(venv, elsewhere):
    out = run([str(venv / "mjcorridor"), "demo", "--episodes", "20", "--no-video"],
              elsewhere).stdout
    assert "transrl-4 on cttc, 7 UAVs, 20 test episodes" in out
    assert sum(rates(out).values()) == pytest.approx(1.0, abs=0.002)     # 3 decimals each
    assert list(elsewhere.iterdir()) == []                                 # nothing written


@pytest.mark.slow
def test_evaluate_flies_a_shipped_policy_by_name(venv, elsewhere):
    out = run([str(venv / "mjcorridor"), "evaluate", "--policy", "transrl-4", "--route",
               "cttc", "--uavs", "5", "--episodes", "20"], elsewhere).stdout
    assert out.startswith("transrl-4 on cttc, 5 UAVs, 20 episodes")
    found = rates(out)
    assert set(found) == {"arrival", "collision", "breach", "timeout"}
    assert sum(found.values()) == pytest.approx(1.0, abs=0.002)
    assert found["arrival"] > 0.9         # TransRL-4 on its paper route (0.99 over 500 episodes)


@pytest.mark.slow
def test_an_unknown_policy_name_lists_the_shipped_ones(venv, elsewhere):
    result = run([str(venv / "mjcorridor"), "evaluate", "--policy", "transrl-9"], elsewhere,
                 check=False)
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and len(lines) == 1
    assert "transrl-9" in lines[0] and "transrl-4" in lines[0] and "transrl-obstacles" in lines[0]


def test_load_policy_finds_a_shipped_name_from_any_directory(monkeypatch, tmp_path):
    import mjcorridor as mjc

    monkeypatch.chdir(tmp_path)
    assert mjc.load_policy("transrl-4").layout == mjc.load_policy("TransRL-4").layout
    with pytest.raises(ValueError, match=r"unknown policy 'transrl-9'.*transrl-4.*"
                                         r"transrl-obstacles"):
        mjc.load_policy("transrl-9")
    with pytest.raises(ValueError, match="does not exist"):
        mjc.load_policy("runs/missing.pt")                  # a path stays a path


def test_a_benchmarl_run_has_a_time_limit_by_default():
    """The README's first BenchMARL command (BenchMARL's 500 iterations, hours on 2 cores)
    stops after the configured minutes unless told otherwise."""
    yaml = pytest.importorskip("yaml")
    conf = ROOT / "mjcorridor" / "training" / "benchmarl_conf" / "config.yaml"
    limit = yaml.safe_load(conf.read_text())["time_limit"]
    assert isinstance(limit, int | float) and 0 < limit <= 60
