"""The step as functions over an explicit state (mjcorridor.stepping, mjcorridor.state): the
functional step is CorridorBatch.step, touches only the state it is given, and a state goes
through state_dict and back whole."""

from dataclasses import replace

import numpy as np
import pytest

import mjcorridor as mjc
from mjcorridor import kernels, stepping
from mjcorridor.obstacles import OBSTACLE_ARRAYS
from mjcorridor.scenarios import HTRANSRL
from mjcorridor.state import SAVED, BatchState
from mjcorridor.traffic import TRAFFIC_ARRAYS
from tests.reference import assert_same_bits

POISSON = mjc.TrafficConfig(schedule="poisson", rate=2.0, continuous=True, horizon=60)
CASES = {
    "random routes": dict(route=4),
    "obstacles": dict(route=4, config=HTRANSRL),
    "poisson traffic": dict(route="ct", config=replace(mjc.EnvConfig(), traffic=POISSON)),
    "network, traffic and obstacles": dict(route="net-merge",
                                           config=replace(HTRANSRL, traffic=POISSON)),
}
BACKENDS = ["numpy"] + (["numba"] if kernels.AVAILABLE else [])


def arrays(state: BatchState) -> dict:
    """Every array of a state by name (the RNG as its state), for bitwise comparisons."""
    out = {name: getattr(state, name) for name in SAVED}
    out.update({f"local.{k}": v for k, v in state.local._asdict().items()})
    out.update({f"where.{k}": v for k, v in state.where._asdict().items()})
    if state.obstacles is not None:
        out.update({f"obstacles.{k}": getattr(state.obstacles, k) for k in OBSTACLE_ARRAYS})
    if state.traffic is not None:
        out.update({f"traffic.{k}": getattr(state.traffic, k) for k in TRAFFIC_ARRAYS})
    out["rng"] = state.rng.bit_generator.state
    return out


def actions(rng: np.random.Generator, b: int, n: int) -> np.ndarray:
    """Random actions biased forward (so that UAVs fly on, meet and end)."""
    a = rng.random((b, n, 3))
    a[..., 0] *= 0.5
    a[..., 1] *= 0.2
    return a


def pair(case: str, backend: str) -> tuple[mjc.CorridorBatch, mjc.CorridorBatch]:
    """Two equal batches of a case, reset with the same seed."""
    made = [mjc.CorridorBatch(3, 6, seed=5, backend=backend, **CASES[case]) for _ in range(2)]
    for batch in made:
        batch.reset(seed=5)
    return made[0], made[1]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("case", list(CASES))
def test_functional_step_is_the_batch_step(case, backend):
    """stepping.step and stepping.observation on a batch's state give every output of
    CorridorBatch.step, bit for bit, and leave the same state."""
    shell, bare = pair(case, backend)
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(40):
        a = actions(rng, shell.num_worlds, shell.num_uavs)
        obs, rewards, terminated, truncated, info = shell.step(a)
        out = stepping.step(bare.static, bare.state, bare.check_actions(a))
        assert_same_bits(obs, stepping.observation(bare.static, bare.state, out.own).as_dict())
        assert_same_bits((rewards, terminated, truncated), (out.rewards, out.terminated,
                                                       out.truncated))
        assert_same_bits(info["reward_terms"], out.terms)
        assert_same_bits((info["active"], info["done_worlds"]), (out.active, out.done))
        if "flights" in info:
            assert_same_bits(info["flights"], out.flights)
        assert_same_bits(arrays(shell.state), arrays(bare.state))
        ended += int(terminated.sum())
    assert ended        # some flights ended by an event: the events were compared too


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("case", ["obstacles", "network, traffic and obstacles"])
def test_step_touches_only_the_state_it_is_given(case, backend):
    """Two states stepped alternately under one static end where each stepped alone ends,
    and the static (corridor table, features, paths) is not written."""
    batch = mjc.CorridorBatch(2, 6, seed=8, backend=backend, **CASES[case])
    batch.reset(seed=8)
    static, rng = batch.static, np.random.default_rng(1)
    first = batch.state.copy()
    second = batch.state.copy()
    for _ in range(5):     # the second state moves on, so that the two differ
        stepping.step(static, second, actions(rng, 2, 6))
    assert not np.array_equal(first.positions, second.positions)
    plans = [[actions(rng, 2, 6) for _ in range(30)] for _ in range(2)]
    fixed = {name: np.copy(a) for name, a in static.packed.arrays().items()}
    fixed["features"] = static.features.copy()
    if static.own_paths is not None:
        fixed["paths"] = np.concatenate([a.ravel() for a in static.own_paths]).copy()
    alone = [first.copy(), second.copy()]
    for state, plan in zip(alone, plans, strict=True):
        for a in plan:
            stepping.step(static, state, a)
    together = [first.copy(), second.copy()]
    for a, b in zip(*plans, strict=True):
        stepping.step(static, together[0], a)
        stepping.step(static, together[1], b)
    for want, got in zip(alone, together, strict=True):
        assert_same_bits(arrays(want), arrays(got))
    now = {name: a for name, a in static.packed.arrays().items()}
    now["features"] = static.features
    if static.own_paths is not None:
        now["paths"] = np.concatenate([a.ravel() for a in static.own_paths])
    assert_same_bits(fixed, now)


def test_copy_is_independent():
    """BatchState.copy: equal arrays, none shared, the RNG's own."""
    batch = mjc.CorridorBatch(2, 5, seed=3, **CASES["network, traffic and obstacles"])
    batch.reset()
    state = batch.state
    copy = state.copy()
    assert_same_bits(arrays(state), arrays(copy))
    mine, theirs = arrays(state), arrays(copy)
    for name in mine:
        if isinstance(mine[name], np.ndarray):
            assert not np.shares_memory(mine[name], theirs[name]), name
    copy.rng.random()
    assert copy.rng.bit_generator.state != state.rng.bit_generator.state


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("case", list(CASES))
def test_state_round_trip_through_state_dict(case, backend):
    """state_dict then load_state_dict into another batch gives the same BatchState (caches
    included) and the same steps from there."""
    batch = mjc.CorridorBatch(3, 6, seed=2, auto_reset=True, backend=backend, **CASES[case])
    batch.reset(seed=2)
    rng = np.random.default_rng(4)
    for _ in range(12):
        batch.step(actions(rng, 3, 6))
    other = mjc.CorridorBatch(3, 6, seed=11, auto_reset=True, backend=backend, **CASES[case])
    other.reset(seed=11)
    other.load_state_dict(batch.state_dict())
    assert_same_bits(arrays(batch.state), arrays(other.state))
    assert_same_bits(batch.observation(), other.observation())
    for _ in range(30):
        a = actions(rng, 3, 6)
        assert_same_bits(batch.step(a)[:4], other.step(a)[:4])
    assert_same_bits(arrays(batch.state), arrays(other.state))
