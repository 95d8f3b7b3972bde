"""No pair missed: the cell lists of mjcorridor.kernels against all pairs, on dense random
states, states on the cells' boundaries and UAVs crossing them in a step at v_max."""

from types import SimpleNamespace

import numpy as np
import pytest

from mjcorridor import kernels
from mjcorridor.config import Limits
from mjcorridor.events import pair_indices, swept_close_pairs
from mjcorridor.names import FLYING, WAITING
from mjcorridor.observations import _nearest_numpy
from mjcorridor.traffic import Traffic

cell_lists = pytest.importorskip("mjcorridor.cell_lists", reason="numba is not installed")
LIMITS = Limits()
STEP = LIMITS.v_max * LIMITS.dt
"""The longest move of a kinematic step."""


def all_swept_pairs(start, end, flying, b, n, d_safe):
    """{(i, j)} rows of the flying pairs the numpy step finds close (all pairs)."""
    first, second = pair_indices(n)
    path = np.stack([start.reshape(b, n, 3), end.reshape(b, n, 3)])
    close = swept_close_pairs(path, d_safe, first, second)[0]
    fly = flying.reshape(b, n)
    w, p = np.nonzero(close & fly[:, first] & fly[:, second])
    return set(zip((w * n + first[p]).tolist(), (w * n + second[p]).tolist(), strict=True))


def kernel_pairs(start, end, flying, b, n, d_safe, grid_from):
    first, second = kernels.swept_pairs(start, end, flying, b, n, d_safe, grid_from)
    assert (first < second).all() and (first // n == second // n).all()
    pairs = set(zip(first.tolist(), second.tolist(), strict=True))
    assert len(pairs) == len(first)                    # none listed twice
    return pairs


def full_speed_moves(rng, count):
    """(count, 3) moves of length v_max dt in random directions (a kinematic step at v_max)."""
    direction = rng.normal(size=(count, 3))
    return STEP * direction / np.linalg.norm(direction, axis=1, keepdims=True)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("b, n, box", [(3, 200, 6.0), (1, 2000, 12.0), (4, 60, 1.5)])
def test_swept_pairs_of_the_cell_list_are_all_pairs_at_v_max(seed, b, n, box):
    """Dense worlds (box: the side of the cube, in d_safe) at v_max in random directions, a
    tenth of the UAVs not flying: the same pairs, with the grid and without."""
    rng = np.random.default_rng(seed)
    d_safe = LIMITS.d_safe
    start = rng.uniform(0.0, box * d_safe, (b * n, 3)) + rng.uniform(-1e3, 1e3, (b, 1, 3)
                                                                     ).repeat(n, 0).reshape(-1, 3)
    end = start + full_speed_moves(rng, b * n)
    flying = rng.random(b * n) > 0.1
    want = all_swept_pairs(start, end, flying, b, n, d_safe)
    assert len(want) > 0
    for grid_from in (0, n + 1):
        assert kernel_pairs(start, end, flying, b, n, d_safe, grid_from) == want


@pytest.mark.parametrize("seed", range(4))
def test_pairs_that_meet_mid_step_across_cell_boundaries_are_found(seed):
    """Head-on pairs at v_max that start just under d_safe + 2 v_max dt apart, astride a
    cell boundary (the cells are that wide), meet in mid step; pairs just too far apart do
    not. Every pair alone in its world, with 60 idle UAVs far away to make a grid."""
    rng = np.random.default_rng(seed)
    d_safe, n = LIMITS.d_safe, 62
    width = (d_safe + 2 * STEP) * (1 + cell_lists.CELL_SLACK)
    gaps = np.array([1 - 1e-9, 1 - 1e-3, 0.5, 1 + 1e-6, 1.01]) * (d_safe + 2 * STEP)
    b = len(gaps)
    start = np.zeros((b, n, 3))
    end = np.zeros((b, n, 3))
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    boundary = width * rng.integers(-50, 50, 3)
    for w, gap in enumerate(gaps):
        start[w, 0] = boundary - 0.5 * gap * axis
        start[w, 1] = boundary + 0.5 * gap * axis
        end[w, 0] = start[w, 0] + STEP * axis
        end[w, 1] = start[w, 1] - STEP * axis
        start[w, 2:] = end[w, 2:] = boundary + 100 * d_safe * rng.normal(size=(n - 2, 3))
    start, end = start.reshape(-1, 3), end.reshape(-1, 3)
    flying = np.ones(b * n, dtype=bool)
    want = all_swept_pairs(start, end, flying, b, n, d_safe)
    assert {w for w in range(b) if (w * n, w * n + 1) in want} == {0, 1, 2}
    assert kernel_pairs(start, end, flying, b, n, d_safe, 0) == want


def numpy_neighbours(pos, flying, b, n, m):
    state = np.concatenate([pos, np.zeros_like(pos)], axis=1)
    return _nearest_numpy(state, flying.reshape(b, n), b, n, m)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("b, n, box, m", [(3, 300, 4.0, 8), (1, 3000, 10.0, 16),
                                          (2, 100, 0.8, 40), (5, 50, 2.0, 49)])
def test_neighbours_of_the_cell_list_are_those_of_all_pairs(seed, b, n, box, m):
    """Dense worlds (box: the side in sensing radii), some UAVs on cell boundaries and some
    at exactly equal distances (ties go to the lower index): the same neighbours, in the
    same order, with the same squared distances."""
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0.0, box, (b * n, 3))
    on_boundary = rng.random(b * n) < 0.2
    pos[on_boundary] = np.round(pos[on_boundary]) * (1 + cell_lists.CELL_SLACK)
    twins = rng.integers(0, b * n, 20)
    pos[twins] = np.round(pos[twins] * 4) / 4          # some at equal distances
    flying = rng.random(b * n) > 0.1
    want = numpy_neighbours(pos, flying, b, n, m)
    for grid_from in (0, n + 1):
        got = kernels.nearest_neighbours(pos, flying, b, n, m, grid_from)
        for a, w in zip(got, want, strict=True):
            np.testing.assert_array_equal(a.reshape(-1), w, strict=True)
    assert want[1].any() and not want[1].all()


@pytest.mark.parametrize("axis", range(3))
def test_a_pair_just_inside_the_sensing_radius_astride_a_cell_boundary_is_seen(axis):
    """One UAV just below the boundary at 0, the other 1 - 1e-9 sensing radii beyond it:
    cells narrower than the radius would put them two cells apart. 60 more UAVs far away
    make a grid."""
    n = 62
    pos = 1e3 + np.random.default_rng(axis).uniform(0.0, 50.0, (n, 3))
    pos[:2] = 0.0
    pos[0, axis] = -1e-7
    pos[1, axis] = 1.0 - 1e-9 - 1e-7
    flying = np.ones(n, dtype=bool)
    near, seen, _ = kernels.nearest_neighbours(pos, flying, 1, n, 4, 0)
    assert near[0, 0] == 1 and near[1, 0] == 0 and seen[:2, 0].all()
    np.testing.assert_array_equal(near, numpy_neighbours(pos, flying, 1, n, 4)[0].reshape(n, 4))


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("b, n, origins, box", [(2, 400, 3, 5.0), (1, 3000, 1, 20.0),
                                                (3, 60, 2, 4.0)])
def test_blocked_departures_of_the_cell_list_are_those_of_traffic_departing(seed, b, n,
                                                                            origins, box):
    """Dense worlds of flying, waiting (due or not) and ended slots in several streams (box:
    the side in clearances): the cell list lets the same slots depart as
    traffic.Traffic.departing, the all-pairs reference."""
    rng = np.random.default_rng(seed)
    clearance = LIMITS.d_safe + 0.5 * LIMITS.a_max * LIMITS.dt ** 2
    pos = rng.uniform(0.0, box * clearance, (b, n, 3))
    status = rng.choice([FLYING, WAITING, 1], size=(b, n), p=[0.3, 0.6, 0.1]).astype(np.int8)
    steps = rng.integers(0, 20, b)
    traffic = SimpleNamespace(due=rng.integers(0, 25, (b, n)),
                              flight=rng.permutation(b * n).reshape(b, n),
                              stream=np.arange(b)[:, None] * origins
                              + rng.integers(0, origins, (b, n)),
                              origins=origins, clearance=clearance)
    want_w, want_i = Traffic.departing(traffic, status, pos, steps)
    due = (status == WAITING) & (traffic.due <= steps[:, None])
    assert 0 < len(want_w) < due.sum()
    for grid_from in (0, n + 1):
        blocked = kernels.blocked_departures(pos.reshape(-1, 3), (status == FLYING).ravel(),
                                             due.ravel(), traffic.flight.ravel(),
                                             traffic.stream.ravel(), b, n, clearance ** 2,
                                             grid_from).reshape(b, n)
        np.testing.assert_array_equal(np.argwhere(due & ~blocked),
                                      np.stack([want_w, want_i], axis=1))
