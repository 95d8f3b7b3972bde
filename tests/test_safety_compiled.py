"""The safety filter's numba kernels (backend "numba") against the numpy reference: the
certificate's verdicts, the QP's Dykstra sweeps, and the whole filter's actions."""

import numpy as np
import pytest
from test_safety_certificate import random_pairs

import mjcorridor as mjc
from mjcorridor.safety import SafetyFilter
from mjcorridor.safety.certificate import brake, certified, check, pair_planes
from mjcorridor.safety.filter import barrier_rows, certified_state, choose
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
        np.testing.assert_array_equal(
            certified(state, accel, CFG.limits, CFG.safety.margin, "numba"), want.all)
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


def test_compiled_pair_planes_match_numpy():
    """Dense random pairs, some sensed one way only: the compiled planes are numpy's (the
    normals exactly; the bounds to rounding), zero where not sensed."""
    for seed in range(5):
        batch, rng = random_pairs(seed)
        p, v = np.asarray(batch.positions), np.asarray(batch.velocities)
        sensed = (rng.random(p.shape[:2] + p.shape[1:2]) < 0.7) & ~np.eye(p.shape[1], dtype=bool)
        want = pair_planes(p, v, sensed, 0.45, CFG.limits)
        got = pair_planes(p, v, sensed, 0.45, CFG.limits, "numba")
        np.testing.assert_allclose(got[0], want[0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(got[1], want[1], rtol=0, atol=1e-12)
        assert not got[0][~sensed].any() and not got[1][~sensed].any()
        np.testing.assert_allclose(np.linalg.norm(got[0][sensed], axis=-1), 1.0)


class Compiled:
    """A batch read with the backend "numba" (the filter's functions dispatch on it)."""

    backend = "numba"

    def __init__(self, batch):
        self._batch = batch

    def __getattr__(self, name):
        return getattr(self._batch, name)


def test_compiled_state_and_barrier_rows_match_numpy():
    """Along random flights with obstacles: the compiled certified state is numpy's (the
    pair planes to rounding, the rest exactly) and so are the half-spaces (the same rows
    active, G and h to rounding), with UAVs near exits, obstacles and pairs sensed."""
    batch = mjc.CorridorBatch(32, 6, route=4, seed=8, config=CFG, auto_reset=True)
    batch.reset(seed=8)
    rng = np.random.default_rng(8)
    active = np.zeros(3)
    for _ in range(20):
        batch.step(rng.random((32, 6, 3)))
        (want_state, want_sel), (got_state, got_sel) = (
            certified_state(b, CFG.safety) for b in (batch, Compiled(batch)))
        np.testing.assert_array_equal(got_sel, want_sel)
        for name, got_f, want_f in zip(want_state._fields, got_state, want_state, strict=True):
            tol = 1e-12 if name in ("normal", "bound") else 0.0
            fields = zip(got_f, want_f, strict=True) if name in ("here", "there") else [
                (got_f, want_f)]
            for a, b in fields:
                np.testing.assert_allclose(a, b, rtol=0, atol=tol, err_msg=name)
        want = barrier_rows(batch, CFG.safety)
        got = barrier_rows(Compiled(batch), CFG.safety)
        np.testing.assert_array_equal(got.group, want.group)
        used = want.h < 1e29
        np.testing.assert_array_equal(got.h < 1e29, used)
        np.testing.assert_allclose(got.g, want.g, rtol=0, atol=1e-12)
        np.testing.assert_allclose(got.h[used], want.h[used], rtol=0, atol=1e-12)
        active += [used[..., 1].sum(), used[..., 3:7].sum(), used[..., 7:].sum()]
    assert active.min() > 10, active


def test_compiled_choose_picks_the_numpy_candidate():
    """Random wanted actions (some at rest, some outward at full thrust) along random
    flights and dense pairs: the compiled choose flies numpy's candidate with numpy's
    infeasible and fallback flags, and every kind of pick occurs."""
    seen = {"certified": 0, "fallback": 0, "infeasible": 0}
    lim, margin = CFG.limits, CFG.safety.margin
    states = []
    batch = mjc.CorridorBatch(16, 6, route=4, seed=11, config=CFG, auto_reset=True)
    batch.reset(seed=11)
    rng = np.random.default_rng(11)
    for step in range(12):
        batch.step(rng.random((16, 6, 3)))
        if step % 3 == 2:
            states.append(certified_state(batch, CFG.safety)[0])
    states += [certified_state(random_pairs(seed)[0], CFG.safety)[0] for seed in range(3)]
    for state in states:
        wanted = rng.normal(size=state.v.shape) * 0.3
        qp = np.clip(rng.normal(size=state.v.shape) * 0.1, -0.17, 0.17)
        want = choose(state, wanted, qp, lim, margin)
        got = choose(state, wanted, qp, lim, margin, "numba")
        for a, b in zip(got, want, strict=True):
            np.testing.assert_array_equal(a, b)
        seen["certified"] += int((~want[1] & ~want[2]).sum())
        seen["fallback"] += int(want[2].sum())
        seen["infeasible"] += int(want[1].sum())
    assert min(seen.values()) > 0, seen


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
