"""The safety filter's numba kernels (backend "numba") against the numpy reference: the
certificate's verdicts, the QP's Dykstra sweeps, and the whole filter's actions."""

import numpy as np
import pytest
from test_safety_certificate import random_pairs

import mjcorridor as mjc
from mjcorridor.safety import SafetyFilter
from mjcorridor.safety.certificate import brake, check
from mjcorridor.safety.filter import certified_state
from mjcorridor.safety.qp import project

pytest.importorskip("numba", reason="numba not installed: the compiled filter is not built")

CFG = mjc.EnvConfig(obstacles=mjc.ObstacleConfig(static=6, mobile=3),
                    safety=mjc.SafetyConfig(mode="cbf"))


def test_compiled_check_gives_the_numpy_verdicts():
    batch = mjc.CorridorBatch(16, 6, route=4, seed=8, config=CFG, auto_reset=True)
    batch.reset(seed=8)
    rng = np.random.default_rng(8)
    both = {True: 0, False: 0}
    for _ in range(15):
        batch.step(rng.random((16, 6, 3)))
        state, sel = certified_state(batch, CFG.safety)
        accel = rng.normal(size=(3, len(sel), 3)) * 0.25
        want = check(state, accel, CFG.limits, CFG.safety.margin)
        got = check(state, accel, CFG.limits, CFG.safety.margin, "numba")
        for name in ("wall", "obstacle", "pair"):
            np.testing.assert_array_equal(getattr(got, name), getattr(want, name))
        for value in (True, False):
            both[value] += int((want.all == value).sum())
    assert min(both.values()) > 100, both


def test_compiled_time_indexed_pair_check_gives_the_numpy_verdicts():
    """Dense random pairs: the compiled check's verdicts of random
    candidates, the brake and holding the velocity are numpy's, and both occur."""
    both = {True: 0, False: 0}
    for seed in range(5):
        batch, rng = random_pairs(seed)
        state, sel = certified_state(batch, CFG.safety)
        v = state.v
        accel = np.stack([rng.normal(size=v.shape) * 0.3, brake(v, CFG.limits),
                          np.zeros_like(v)])
        want = check(state, accel, CFG.limits, CFG.safety.margin)
        got = check(state, accel, CFG.limits, CFG.safety.margin, "numba")
        for name in ("wall", "obstacle", "pair"):
            np.testing.assert_array_equal(getattr(got, name), getattr(want, name))
        for value in (True, False):
            both[value] += int((want.pair == value).sum())
    assert min(both.values()) > 20, both


def test_compiled_dykstra_matches_numpy():
    rng = np.random.default_rng(9)
    a0, g = rng.normal(size=(300, 3)) * 0.4, rng.normal(size=(300, 6, 3))
    h, v = rng.uniform(-0.1, 0.2, (300, 6)), rng.normal(size=(300, 3)) * 0.5
    want = project(a0, g, h, v, 0.3, 1.5, 1.0, 50)
    np.testing.assert_allclose(project(a0, g, h, v, 0.3, 1.5, 1.0, 50, "numba"), want,
                               atol=1e-12)


def test_a_numba_batch_flies_the_same_filtered_actions():
    runs = []
    for backend in ("numpy", "numba"):
        batch = mjc.CorridorBatch(8, 6, route="cttc", seed=10, config=CFG, backend=backend)
        batch.reset(seed=10)
        rng = np.random.default_rng(10)
        filt, out = SafetyFilter(CFG), []
        for _ in range(12):
            res = filt(batch, rng.random((8, 6, 3)))
            out.append(res.actions)
            batch.step(res.actions)
        runs.append(np.stack(out))
    np.testing.assert_allclose(runs[1], runs[0], atol=1e-9)
