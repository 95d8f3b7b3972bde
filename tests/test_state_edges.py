"""The edges of a batch's state: the memory a batch needs (estimated and refused before it
is allocated), load_state_dict atomic and complete (one ValueError and nothing changed, or
exactly what a fresh batch loading the same state does), set_state's bounds, and actions
and sizes of the wrong type."""

import copy
import tracemalloc
import warnings
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import mjcorridor as mjc
from mjcorridor import events, observations
from mjcorridor.batch import (
    ARRIVED,
    FLYING,
    POSITION_BOUND,
    SPEED_BOUND,
    available_memory,
    memory_estimate,
)
from mjcorridor.config import ObservationConfig, ObstacleConfig, TrafficConfig
from mjcorridor.networks import Network, RandomNetworks, network

POISSON = TrafficConfig(schedule="poisson", rate=5.0)
FLOW = TrafficConfig(schedule="poisson", rate=0.5, continuous=True, horizon=60)
OBSTACLES = ObstacleConfig(static=2, mobile=2)
KINDS = {   # name: (B, N, route, config)
    "route": (2, 4, "cttc", mjc.EnvConfig()),
    "obstacles": (2, 4, "cttc", replace(mjc.EnvConfig(), obstacles=OBSTACLES)),
    "pool": (2, 4, 3, replace(mjc.EnvConfig(), obstacles=OBSTACLES)),
    "traffic": (2, 5, "cttc", replace(mjc.EnvConfig(), traffic=FLOW)),
    "network": (2, 6, "net-diamond", replace(mjc.EnvConfig(), traffic=FLOW)),
    "random networks": (2, 6, RandomNetworks(5, merges=1, splits=1),
                        replace(mjc.EnvConfig(), traffic=FLOW)),
}
HALF = 0.5


def make(kind, seed=0):
    b, n, route, config = KINDS[kind]
    return mjc.CorridorBatch(b, n, route=route, seed=seed, config=config)


_FLOWN = {}


def flown(kind):
    """A batch of `kind` after a reset and a few steps (a fresh copy each call)."""
    if kind not in _FLOWN:
        batch = make(kind)
        batch.reset()
        rng = np.random.default_rng(1)
        for _ in range(4):
            batch.step(rng.uniform(0.2, 0.8, (batch.num_worlds, batch.num_uavs, 3)))
        _FLOWN[kind] = batch
    return copy.deepcopy(_FLOWN[kind])


def same(a, b) -> bool:
    """Bitwise equality of nested dicts, lists, arrays and scalars."""
    if isinstance(a, dict):
        return (isinstance(b, dict) and a.keys() == b.keys()
                and all(same(a[k], b[k]) for k in a))
    if isinstance(a, list | tuple) and not isinstance(a, np.ndarray):
        return (isinstance(b, list | tuple) and len(a) == len(b)
                and all(same(x, y) for x, y in zip(a, b, strict=True)))
    if not isinstance(a, np.ndarray | np.generic):          # Python scalars (the RNG's)
        return type(a) is type(b) and repr(a) == repr(b)
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def snapshot(batch):
    """The batch's state and what its next two steps give (on a copy, so nothing moves)."""
    other = copy.deepcopy(batch)
    outputs = [other.observation()]
    actions = np.full((batch.num_worlds, batch.num_uavs, 3), HALF)
    for _ in range(2):
        obs, rewards, terminated, truncated, info = other.step(actions)
        outputs.append([obs, rewards, terminated, truncated, info["status"]])
    return batch.state_dict(), outputs


def assert_refused_and_unchanged(batch, state, match=None):
    before = snapshot(batch)
    with pytest.raises(ValueError, match=match) as err:
        batch.load_state_dict(state)
    assert "\n" not in str(err.value)
    assert same(snapshot(batch), before)


# ---------------------------------------------------------------- memory


@pytest.mark.parametrize("b, n, route, config", [
    (2, 250, "cttc", replace(mjc.EnvConfig(), traffic=POISSON)),
    (40, 50, "cttc", mjc.EnvConfig()),
    (3, 150, "net-diamond", replace(mjc.EnvConfig(), traffic=POISSON, obstacles=OBSTACLES)),
    (2, 200, "cttc", replace(mjc.EnvConfig(), traffic=POISSON,
                             observation=ObservationConfig(max_neighbors=32))),
])
def test_the_memory_estimate_bounds_the_measured_peak_within_a_factor_of_4(b, n, route,
                                                                          config):
    events.pair_indices.cache_clear()          # their caches are part of what a batch needs
    observations.directed_pairs.cache_clear()
    tracemalloc.start()
    try:
        batch = mjc.CorridorBatch(b, n, route=route, seed=0, config=config)
        batch.reset()
        for _ in range(3):
            batch.step(np.full((b, n, 3), HALF))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    estimate = memory_estimate(b, n, "kinematic", config)
    assert peak <= estimate <= 4 * peak


def test_a_batch_that_cannot_fit_is_refused_in_one_line_before_allocating():
    if available_memory() is None:
        pytest.skip("this machine does not tell its available memory")
    config = replace(mjc.EnvConfig(), traffic=POISSON)
    tracemalloc.start()
    try:
        with pytest.raises(ValueError, match=r"num_worlds=1, num_uavs=1000000\) needs about "
                                             r"[\d.e+]+ GiB .* of memory available") as err:
            mjc.CorridorBatch(1, 10 ** 6, config=config)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert "\n" not in str(err.value)
    assert peak < 10 * 2 ** 20          # nothing of the size of N UAVs was allocated


@pytest.mark.parametrize("sizes", [{"num_uavs": True}, {"num_worlds": True},
                                   {"num_uavs": np.bool_(True)}])
def test_bool_sizes_are_refused(sizes):
    with pytest.raises(ValueError, match=r"must be a positive integer, got (np\.)?True"):
        mjc.CorridorBatch(**{"num_worlds": 1, "num_uavs": 2, **sizes})


def test_a_config_that_is_not_an_envconfig_is_a_type_error():
    with pytest.raises(TypeError, match="config must be an EnvConfig, got dict"):
        mjc.CorridorBatch(1, 2, config={"limits": None})


# ---------------------------------------------------------------- actions


@pytest.mark.parametrize("dtype", [complex, bool, str, object])
def test_actions_that_are_not_real_numbers_are_refused_without_a_cast(dtype):
    batch = flown("route")
    before = snapshot(batch)
    actions = np.full((2, 4, 3), HALF).astype(dtype)
    with warnings.catch_warnings():
        warnings.simplefilter("error")           # no ComplexWarning: refused, not cast
        with pytest.raises(TypeError, match="actions must be real numbers") as err:
            batch.step(actions)
    assert "\n" not in str(err.value)
    assert same(snapshot(batch), before)


def test_integer_actions_are_taken_as_numbers():
    batch = flown("route")
    other = copy.deepcopy(batch)
    ones = np.ones((2, 4, 3), dtype=np.int64)
    assert same(batch.step(ones)[1], other.step(ones.astype(float))[1])


def test_difficulty_must_be_a_real_number():
    batch = make("route")
    for value in ("0.5", True, None, float("nan"), 7.0):
        with pytest.raises(ValueError, match="difficulty must be in"):
            batch.difficulty = value
    assert batch.difficulty == 1.0


# ---------------------------------------------------------------- set_state


def test_set_state_cannot_make_an_ended_traffic_flight_fly_again():
    batch = flown("traffic")
    w, i = np.argwhere(batch.status == FLYING)[0]
    status = np.array(batch.status)
    status[w, i] = ARRIVED
    batch.set_state(status=status)          # ending a flight is a state
    status[w, i] = FLYING
    before = snapshot(batch)
    with pytest.raises(ValueError, match=f"status FLYING for uav_{i} in world {w}, whose "
                                         f"flight ended") as err:
        batch.set_state(status=status)
    assert "\n" not in str(err.value)
    assert same(snapshot(batch), before)


@pytest.mark.parametrize("field, value, message", [
    ("velocities", 1e300, "velocities must be at most"),
    ("velocities", SPEED_BOUND * 1.5 * 1.01, "velocities must be at most"),
    ("positions", 1e300, r"positions must have coordinates within \+-1e\+06"),
    ("positions", POSITION_BOUND * 1.5, "positions must have coordinates within"),
])
def test_set_state_refuses_a_speed_or_position_beyond_the_bounds(field, value, message):
    batch = flown("obstacles")
    array = np.array(getattr(batch, field))
    array[1, 2] = [value, 0.0, 0.0]
    before = snapshot(batch)
    with pytest.raises(ValueError, match=message):
        batch.set_state(**{field: array})
    assert same(snapshot(batch), before)


def test_the_fastest_and_farthest_state_set_gives_finite_observations():
    batch = flown("obstacles")
    v_max = batch.config.limits.v_max
    velocities = np.zeros(batch.velocities.shape)
    velocities[:, :, 0] = SPEED_BOUND * v_max      # at the bound: taken
    positions = np.full(batch.positions.shape, POSITION_BOUND)
    obs = batch.set_state(positions=positions, velocities=velocities,
                          obstacle_positions=np.full(batch.obstacle_positions.shape,
                                                     -POSITION_BOUND))
    assert all(np.isfinite(v).all() for v in obs.values())
    obs = batch.step(np.full((2, 4, 3), HALF))[0]
    assert all(np.isfinite(v).all() for v in obs.values())


# ---------------------------------------------------------------- load_state_dict


def _nested(state, *keys):
    for key in keys[:-1]:
        state = state[key]
    return state, keys[-1]


@pytest.mark.parametrize("kind, keys, change, message", [
    ("network", ("paths", "corridors"), lambda a: a.__setitem__((0, 0, 0), 999),
     "saved batch paths corridors of uav_0 in world 0 is not that of its path"),
    ("network", ("paths", "path_index"), lambda a: a[:, :-1],
     r"saved batch path_index has shape \(2, 5\), expected \(2, 6\)"),
    ("route", ("routes", "radius"), lambda a: a.__setitem__((1, 2), np.nan),
     "saved batch routes radius of corridor_2 in world 1 must be finite"),
    ("route", ("routes", "radius"), lambda a: a.__setitem__((0, 1), -2.0),
     r"saved batch routes radius of corridor_1 in world 0 must be in \[1e-06"),
    ("route", ("routes", "rotation"), lambda a: a.__setitem__((0, 3, 0, 0), 7.0),
     "saved batch routes rotation of corridor_3 in world 0 must be a rotation"),
    ("obstacles", ("obstacles", "positions"), lambda a: a.__setitem__((0, 1, 2), np.nan),
     "saved batch obstacles array 'positions' must be finite"),
    ("pool", ("pool", "mu"), lambda a: a.__setitem__((5, 1), np.pi),
     "saved batch pool mu of corridor_1 in world 5"),
    ("traffic", ("traffic", "point"), lambda a: a.__setitem__((1, 1), 99),
     r"saved traffic point must hold a spawn point in \[0, 19\): uav_1 in world 1"),
    ("random networks", ("paths", "graphs"), lambda a: a.__setitem__(1, {"entry_disc": []}),
     r"saved batch paths graphs\[1\] is not a network of this batch"),
])
def test_a_bad_saved_array_is_refused_before_anything_is_written(kind, keys, change, message):
    batch = flown(kind)
    state = batch.state_dict()
    parent, key = _nested(state, *keys)
    parent[key] = np.array(parent[key]) if not isinstance(parent[key], list) else parent[key]
    result = change(parent[key])
    if result is not None:
        parent[key] = result
    assert_refused_and_unchanged(batch, state, message)


@pytest.mark.parametrize("key, value, message", [
    ("pool_next", -5, "saved batch pool_next must be an integer"),
    ("difficulty", 7.0, r"saved batch difficulty must be in \(0, 1\], got 7.0"),
    ("rng", {"bit_generator": "MT19937"}, "saved batch rng is not the state"),
    ("num_uavs", True, "saved batch has num_uavs=True"),
    ("velocities", None, "saved batch velocities must be at most"),
    ("status", None, "saved batch status has WAITING slots, but this batch has no traffic"),
])
def test_a_bad_saved_value_is_refused_before_anything_is_written(key, value, message):
    batch = flown("pool")
    state = batch.state_dict()
    if key == "velocities":
        value = np.array(state[key])
        value[0, 0] = [1e300, 0.0, 0.0]
    elif key == "status":
        value = np.array(state[key])
        value[1, 1] = 6
    state[key] = value
    assert_refused_and_unchanged(batch, state, message)


@pytest.mark.parametrize("key", ["steps", "routes", "rng", "pool_next"])
def test_a_missing_key_is_a_value_error_naming_it(key):
    batch = flown("route")
    state = batch.state_dict()
    del state[key]
    assert_refused_and_unchanged(batch, state, f"saved batch misses the key '{key}'")


def test_random_networks_resume_in_a_fresh_batch_exactly_as_the_batch_goes_on():
    """Its networks' packed paths and origin discs come back with the state (they were left
    as the fresh batch had them, so a refilled slot spawned at the origin of the frame)."""
    batch = flown("random networks")
    fresh = make("random networks", seed=5)
    fresh.load_state_dict(batch.state_dict())
    actions = np.full((2, 6, 3), HALF)
    for _ in range(40):
        ours, theirs = batch.step(actions), fresh.step(actions)
        assert same(ours[:4], theirs[:4])
        np.testing.assert_array_equal(fresh.positions, batch.positions)


def test_a_network_with_a_huge_disc_number_is_refused_without_counting_to_it():
    """A saved graph's disc numbers reach Network: 2**40 once built a set of 2**40 ints."""
    merge = network("net-merge")
    with pytest.raises(ValueError, match=r"disc_\d+ is used by no corridor \(discs are "
                                         r"numbered 0..1099511627776\)"):
        Network(merge.corridors, merge.entry_disc, merge.exit_disc[:-1] + (2 ** 40,))


# ---------------------------------------------------------------- the property

VALUES = (np.nan, np.inf, -1, -5, 999, 1e300, 0, 0.5, 7.0, 2 ** 40, -1e7)
OPS = ("set", "set", "set", "shape", "dtype", "delete", "replace")


def _leaves(state, prefix=()):
    """Paths (key tuples) to every array and scalar of a saved state."""
    out = []
    items = (state.items() if isinstance(state, dict)
             else enumerate(state) if isinstance(state, list) else ())
    for key, value in items:
        if isinstance(value, dict | list):
            out += [prefix + (key,)] + _leaves(value, prefix + (key,))
        else:
            out.append(prefix + (key,))
    return out


def _mutate(state, path, op, at, value):
    parent, key = _nested(state, *path)
    leaf = parent[key]
    if op == "delete" and isinstance(parent, dict):
        del parent[key]
    elif op == "replace" or not isinstance(leaf, np.ndarray | int | float | np.generic):
        parent[key] = value
    elif op == "shape":
        parent[key] = np.asarray(leaf)[:-1] if np.ndim(leaf) else np.array([leaf])
    elif op == "dtype":
        parent[key] = np.asarray(leaf).astype(complex if at % 2 else str)
    else:
        array = np.array(leaf)
        if array.size == 0:
            parent[key] = value
            return
        if not np.can_cast(np.min_scalar_type(value), array.dtype, casting="safe"):
            array = array.astype(float)
        array.flat[at % array.size] = value
        parent[key] = array if np.ndim(leaf) else array[()]


@settings(max_examples=300, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(kind=st.sampled_from(list(KINDS)), leaf=st.integers(0, 10 ** 6),
       op=st.sampled_from(OPS), at=st.integers(0, 10 ** 6), value=st.sampled_from(VALUES))
def test_a_mutated_state_is_refused_unchanged_or_taken_as_a_fresh_batch_takes_it(
        kind, leaf, op, at, value):
    batch = flown(kind)
    state = batch.state_dict()
    leaves = _leaves(state)
    _mutate(state, leaves[leaf % len(leaves)], op, at, value)
    before = snapshot(batch)
    try:
        batch.load_state_dict(copy.deepcopy(state))
    except ValueError as err:
        assert "\n" not in str(err)
        assert same(snapshot(batch), before)
        return
    fresh = make(kind, seed=3)
    fresh.load_state_dict(copy.deepcopy(state))
    ours = snapshot(batch)
    assert same(ours, snapshot(fresh))
    for obs in [ours[1][0]] + [step[0] for step in ours[1][1:]]:
        assert all(np.isfinite(v).all() for v in obs.values())
