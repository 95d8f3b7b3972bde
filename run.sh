#!/usr/bin/env bash
# mjcorridor's two commands:
#   bash run.sh demo [ARGS]   the main job: evaluate the shipped policy on route cttc and
#                             print the per-UAV outcome table (see python -m eval.demo --help)
#   bash run.sh test [ARGS]   the test suite (pytest ARGS)
# Both create or reuse the virtual environment .venv (override with MJC_VENV) and install
# what is missing: torch 2.13.0 (CPU) first, then this package with its [dev] extra (the
# tests also take the [distributed] extra: Ray, [torchrl]: TorchRL, BenchMARL, SB3, and
# [fast]: numba for the compiled backend).
# As root on Debian they also apt-get install what is missing of headless GL and, for test,
# of a virtual X server (xvfb, libglx-mesa0) for the tests of MuJoCo's viewer window.
# Each stage that installs something says so on stderr, with roughly how long it takes
# (a first run: a few minutes, most of it torch); a run with everything there says nothing.
set -euo pipefail
cd "$(dirname "$0")"
venv=${MJC_VENV:-.venv}
python=$venv/bin/python

say() { echo "run.sh: $*" >&2; }

ensure_gl() {  # $@: more Debian packages to install with them when missing
  # Headless OpenGL for MP4 rendering (EGL; OSMesa as fallback), Debian package names.
  local pkgs="libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0 libosmesa6 $*"
  if ! dpkg -s $pkgs >/dev/null 2>&1 && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    say "installing headless GL with apt-get ($pkgs; about 1 minute)"
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
      --no-install-recommends $pkgs >/dev/null
  fi
}
# The viewer-window tests (tests/test_viewer.py) start Xvfb themselves; GLFW draws with GLX.
DISPLAY_TEST_PKGS="xvfb libglx-mesa0"

ensure_python() {  # $1: the extras to install, e.g. dev or dev,distributed
  if [ ! -x "$python" ]; then
    say "creating the virtual environment $venv (a few seconds)"
    python3 -m venv "$venv"
  fi
  if ! "$python" -c "import torch" 2>/dev/null; then
    say "installing torch 2.13.0 into $venv (about 1 to 5 minutes: a large download)"
    "$python" -m pip install -q "torch==2.13.0"
  fi
  local stamp=$venv/.mjcorridor-installed-${1/,/-}
  if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
    say "installing mjcorridor[$1] and its dependencies into $venv (about 1 to 3 minutes)"
    "$python" -m pip install -q -e ".[$1]"
    touch "$stamp"
  fi
}

cmd=${1:-}
[ $# -gt 0 ] && shift
case "$cmd" in
  demo) ensure_gl; ensure_python dev; MUJOCO_GL=${MUJOCO_GL:-egl} exec "$python" -m eval.demo "$@" ;;
  test) ensure_gl $DISPLAY_TEST_PKGS; ensure_python dev,distributed,torchrl,fast; MUJOCO_GL=${MUJOCO_GL:-egl} exec "$python" -m pytest "$@" ;;
  *) echo "usage: bash run.sh demo|test [ARGS]" >&2; exit 2 ;;
esac
