"""Compiled kernels of the step (docs/design.md section 16): the observation neighbours,
the swept collision pairs and the traffic departures' clearance, found in O(N) per world
with a cell list, the kinematic step from the actions to the statuses, rewards and own
states in one call, and the neighbour tokens in two.

The numpy step compares every pair of UAVs of a world (its arrays grow as N^2); these
kernels hash each flying UAV into a uniform grid of cells at least as wide as the search
radius, so that a pair within that radius lies in adjacent cells, and test only the UAVs of
the 27 cells around each UAV. The arithmetic of each pair test is that of the numpy step,
operation for operation, so the results are the same bits. Worlds with fewer than
cell_lists.ALL_PAIRS_BELOW flying UAVs skip the grid and test all their pairs (the same
result, cheaper).

The kernels are compiled by numba in mjcorridor.cell_lists, mjcorridor.step_kernels and
mjcorridor.obs_kernels
(``@njit(cache=True)``: the machine code is cached in ``__pycache__`` next to them, which git
ignores), imported at their first call; the functions here hand on to them. Without numba
``AVAILABLE`` is False and ``require()`` raises one line; the numpy backend needs none of
this.
"""

from __future__ import annotations

from functools import cache
from importlib import import_module
from importlib.util import find_spec

import numpy as np

from .config import BACKENDS

AVAILABLE = find_spec("numba") is not None
"""Whether numba is installed (the "numba" backend needs it)."""
PROBE_ROWS = 512
"""Observers of turns_like_matmul's random check."""
CELL_UAV_BYTES = 96
"""Bytes per UAV of a kernel's cell list and outputs (memory_estimate's O(N) pair term)."""


def require(backend: str) -> None:
    """ValueError (one line) unless `backend` is one of BACKENDS and can run here."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "numba" and not AVAILABLE:
        raise ValueError("backend 'numba' needs numba, which is not installed "
                         "(pip install numba), or use backend='numpy'")


@cache
def _compiled(module: str):
    """The compiled module `module` of this package (imported once: importing it at every
    call costs more than a small kernel)."""
    return import_module(f".{module}", __package__)


def nearest_neighbours(*args):
    """cell_lists.nearest_neighbours(*args): each flying UAV's m nearest flying UAVs."""
    return _compiled("cell_lists").nearest_neighbours(*args)


def swept_pairs(*args):
    """cell_lists.swept_pairs(*args): the flying pairs that come within d_safe."""
    return _compiled("cell_lists").swept_pairs(*args)


def blocked_departures(*args):
    """cell_lists.blocked_departures(*args): the due slots whose spawn point is not clear."""
    return _compiled("cell_lists").blocked_departures(*args)


def kinematic_step(*args):
    """step_kernels.kinematic_step(*args): a kinematic env step of every world, from the
    actions to the statuses, reward terms and own states."""
    return _compiled("step_kernels").kinematic_step(*args)


def own_state(*args):
    """obs_kernels.own_state(*args): the own states of some UAVs (observations.own_state)."""
    return _compiled("obs_kernels").own_state(*args)


def observe(*args):
    """obs_kernels.observe(*args): the neighbour tokens and mask in one call (where
    turns_like_matmul holds)."""
    return _compiled("obs_kernels").observe(*args)


@cache
def turns_like_matmul(m: int) -> bool:
    """Whether obs_kernels.observe turns each observer's 2m neighbour differences into its
    frame with the bits of the np.matmul that neighbor_tokens calls (the BLAS numpy was
    built with, on this CPU): compared on PROBE_ROWS random observers, rows and rotations of
    magnitudes 1e-6 to 1e6 with zeros of both signs."""
    rng = np.random.default_rng(0)
    rows = (rng.normal(size=(PROBE_ROWS, 2 * m, 3))
            * 10.0 ** rng.integers(-6, 7, (PROBE_ROWS, 2 * m, 1)))
    rotation = rng.normal(size=(PROBE_ROWS, 3, 3))
    for a in (rows, rotation):
        a[rng.random(a.shape) < 0.2] = 0.0
        a[rng.random(a.shape) < 0.1] = -0.0
    want = np.matmul(rows, np.ascontiguousarray(np.swapaxes(rotation, -1, -2)))
    got = _compiled("obs_kernels").blas_turned(rows, rotation)
    return want.tobytes() == got.tobytes()


def pair_gaps(*args):
    """obs_kernels.pair_gaps(*args): the scaled state, the observation neighbours and the
    state differences that neighbour tokens turn into the observer's frame."""
    return _compiled("obs_kernels").pair_gaps(*args)


def tokens(*args):
    """obs_kernels.tokens(*args): the neighbour tokens and mask, obstacles merged in
    (observations.neighbor_tokens)."""
    return _compiled("obs_kernels").tokens(*args)


def track(*args):
    """step_kernels.track(*args): the UAVs' current corridors gathered and measured."""
    return _compiled("step_kernels").track(*args)
