"""Random bad input at every public door (Hypothesis, derandomised and bounded in time).

Every case ends one of two ways: one clear error (ValueError or TypeError; NotACheckpoint, a
ValueError, for files), on one line, and nothing changed (a batch's saved state and its next
step are bit for bit what they were); or the input is accepted, and what comes out is finite.
The case counts per test are the ``max_examples`` below (README "Testing").

Derandomised means the same cases for the same imported code, not in every run: Hypothesis
also draws constants found in the source of the project's modules imported so far (not
tests), so a test run alone, in a subset of files or in the whole suite (where every module
is imported by then) draws different cases, and an edit to any module can change them. With
every mjcorridor module imported the constructor test drew ``route=1133228231`` (the batch
drew that many letters: the whole suite's OOM at 24 GB); the test
``test_a_route_spec_is_bounded_before_anything_is_drawn`` keeps that door shut in every run.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import mjcorridor as mjc
from mjcorridor.routes import MAX_CORRIDORS, make_route
from mjcorridor.scene import read_layout
from mjcorridor.transrl import NotACheckpoint, load_checkpoint

ROOT = Path(__file__).resolve().parents[1]
POLICY = ROOT / "assets" / "policies" / "transrl-4.pt"
SCENE = ROOT / "assets" / "scenes" / "cttc.xml"


def fuzz(examples: int):
    return settings(max_examples=examples, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.function_scoped_fixture])


# ---------------------------------------------------------------------- what counts
def one_clear_error(err: BaseException, *names: str) -> None:
    """A ValueError or TypeError whose message is one non-empty line naming one of names."""
    assert isinstance(err, ValueError | TypeError), f"{type(err).__name__}: {err}"
    message = str(err)
    assert message and "\n" not in message, repr(message)
    assert len(message) < 400, message
    if names:
        assert any(n.lower() in message.lower() for n in names), (names, message)


def refused_or_accepted(call, *names: str):
    """call() -> its result, or None after checking its refusal."""
    try:
        result = call()
    except Exception as err:  # noqa: BLE001 - the test is what the exception is
        one_clear_error(err, *names)
        event("refused")
        return None
    event("accepted")
    return result


def snapshot(batch: mjc.CorridorBatch) -> dict:
    """Everything about a kinematic batch: its saved state and the step it would take next
    (on a copy, with fixed actions)."""
    probe = copy.deepcopy(batch)
    step = probe.step(np.full((batch.num_worlds, batch.num_uavs, 3), 0.5))
    return {"state": batch.state_dict(), "observation": batch.observation(), "step": step}


def assert_same(a, b, where: str = "") -> None:
    if isinstance(a, dict):
        assert isinstance(b, dict) and sorted(a, key=str) == sorted(b, key=str), where
        for key in a:
            assert_same(a[key], b[key], f"{where}/{key}")
    elif isinstance(a, list | tuple):
        assert isinstance(b, list | tuple) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same(x, y, f"{where}[{i}]")
    elif isinstance(a, np.ndarray | torch.Tensor):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=where, strict=True)
    else:
        assert a == b or (a != a and b != b), (where, a, b)


def all_finite(obs: dict[str, np.ndarray]) -> bool:
    return all(np.isfinite(v).all() for v in obs.values() if v.dtype.kind == "f")


# ---------------------------------------------------------------------- values
FLOATS = st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from(
    [0.0, -0.0, -1.0, 1e-300, 1e300, -1e300, 0.5, 2.5])
INTS = st.integers(-(2**70), 2**70) | st.sampled_from([0, -1, 1, 2, 3, 2**31, 2**63])
JUNK = st.one_of(
    st.none(), st.booleans(), INTS, FLOATS, st.complex_numbers(allow_nan=True),
    st.text(max_size=4), st.binary(max_size=4), st.lists(FLOATS, max_size=4).map(tuple),
    st.sampled_from([np.int64(3), np.float32(2.5), np.nan, np.array([1.0, 2.0]), object(),
                     {"a": 1}, [1, 2, 3], ("a", 0, 0), (1.0, 2.0)]))

CONFIGS = [mjc.Limits, mjc.CorridorSampling, mjc.Rewards, mjc.ObservationConfig,
           mjc.SpawnConfig, mjc.PhysicsConfig, mjc.ObstacleConfig, mjc.TrafficConfig]


@st.composite
def config_fields(draw):
    cls = draw(st.sampled_from(CONFIGS))
    names = [f.name for f in dataclasses.fields(cls)]
    chosen = draw(st.lists(st.sampled_from(names), min_size=1, max_size=3, unique=True))
    return cls, {name: draw(JUNK) for name in chosen}


@fuzz(1000)
@given(config_fields())
def test_config_fields_are_checked_at_construction(case):
    cls, values = case
    made = refused_or_accepted(lambda: cls(**values), *values)
    if made is None:               # the refusal names the class too
        with pytest.raises((ValueError, TypeError), match=cls.__name__):
            cls(**values)
    else:           # accepted: kept as numbers a batch can use
        for f in dataclasses.fields(made):
            value = getattr(made, f.name)
            if isinstance(value, float):
                assert math.isfinite(value), (cls.__name__, f.name, value)
            if isinstance(value, tuple):
                assert all(isinstance(v, int | float) and math.isfinite(v) for v in value)


@fuzz(100)
@given(st.sampled_from(["limits", "corridors", "rewards", "observation", "spawn", "physics",
                        "obstacles", "traffic"]), JUNK)
def test_env_config_sections_must_be_their_classes(section, value):
    refused_or_accepted(lambda: mjc.EnvConfig(**{section: value}), f"EnvConfig.{section}")


# ---------------------------------------------------------------------- constructing a batch
@fuzz(300)
@given(st.fixed_dictionaries({}, optional={
    "num_worlds": JUNK | st.integers(1, 3), "num_uavs": JUNK | st.integers(1, 4),
    "route": JUNK | st.sampled_from(["cttc", "x", "", "net-merge", "net-nowhere", 0, -2, 3,
                                     MAX_CORRIDORS + 1, 2**40, "c" * (MAX_CORRIDORS + 1)]),
    "mode": JUNK | st.sampled_from(["kinematic", "physic"]),
    "seed": JUNK | st.integers(0, 9), "difficulty": JUNK | st.floats(0, 1),
    "test": JUNK, "auto_reset": JUNK, "scenario": JUNK | st.sampled_from(["htransrl-l20"]),
}))
def test_batch_constructor_refuses_bad_arguments_in_one_line(kwargs):
    batch = refused_or_accepted(lambda: mjc.CorridorBatch(**kwargs))
    if batch is not None:
        obs, _ = batch.reset()
        assert all_finite(obs)


@pytest.mark.parametrize("route", [MAX_CORRIDORS + 1, 2**62, np.int64(10**12),
                                   "c" * (MAX_CORRIDORS + 1)])
def test_a_route_spec_is_bounded_before_anything_is_drawn(route):
    """A route of more than MAX_CORRIDORS corridors is refused in one line naming the bound,
    by the batch and by make_route, and the refusal allocates nothing of the route's size
    (before the bound, CorridorBatch(route=1133228231) drew that many letters: 8 GB at once,
    then a Python string of them; the counts here fail at once without the bound)."""
    tracemalloc.start()
    try:
        with pytest.raises(ValueError, match=f"route .*{MAX_CORRIDORS}") as refused:
            mjc.CorridorBatch(2, 3, route)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    one_clear_error(refused.value, "route")
    assert peak < 2**20, peak
    with pytest.raises(ValueError, match=f"route .*{MAX_CORRIDORS}"):
        make_route(route, rng=np.random.default_rng(0))


def test_a_route_of_max_corridors_is_taken():
    assert mjc.CorridorBatch(1, 2, "c" * MAX_CORRIDORS).num_corridors == MAX_CORRIDORS
    assert len(make_route(MAX_CORRIDORS, rng=np.random.default_rng(0))) == MAX_CORRIDORS


# ---------------------------------------------------------------------- stepping
def make_batch(kind: str) -> mjc.CorridorBatch:
    config = mjc.EnvConfig()
    if kind == "obstacles":
        config = dataclasses.replace(config, obstacles=mjc.ObstacleConfig(static=2, mobile=1))
        config = dataclasses.replace(config, observation=dataclasses.replace(
            config.observation, obstacle_slots=2, token_types=True))
    if kind == "poisson":
        config = dataclasses.replace(config, traffic=mjc.TrafficConfig(
            schedule="poisson", rate=0.5, continuous=True))
    route = "net-merge" if kind == "network" else "cttc"
    batch = mjc.CorridorBatch(2, 3, route, seed=1, config=config)
    batch.reset()
    for _ in range(3):
        batch.step(mjc.ScriptedPolicy(config).act(batch.observation()))
    return batch


BATCHES = {kind: make_batch(kind) for kind in ("plain", "obstacles", "poisson", "network")}

ACTIONS = st.one_of(
    JUNK,
    hnp.arrays(st.sampled_from([np.float64, np.float32, np.int64, np.bool_, np.complex128]),
               st.sampled_from([(2, 3, 3), (2, 3), (3, 3, 3), (2, 3, 2), (6, 3), (2, 3, 3, 1)]),
               elements=None),
    hnp.arrays(np.float64, (2, 3, 3), elements=FLOATS),
    hnp.arrays(np.float64, (2, 3, 3), elements=st.floats(0, 1)),
    hnp.arrays(object, (2, 3, 3), elements=JUNK))


@fuzz(500)
@given(st.sampled_from(sorted(BATCHES)), ACTIONS)
def test_step_refuses_bad_actions_and_changes_nothing(kind, actions):
    batch = copy.deepcopy(BATCHES[kind])
    before = snapshot(batch)
    out = refused_or_accepted(lambda: batch.step(actions), "action")
    if out is None:
        assert_same(snapshot(batch), before)
    else:
        assert all_finite(out[0])


def state_arrays(batch: mjc.CorridorBatch, w: int):
    n, k = batch.num_uavs, batch.num_corridors
    m = 0 if batch.config.obstacles.count == 0 else batch.obstacle_positions.shape[1]
    near = st.sampled_from
    floats = FLOATS | st.floats(-30, 30)
    return {
        "positions": hnp.arrays(np.float64, near([(w, n, 3), (w, n), (w + 1, n, 3)]),
                                elements=floats),
        "velocities": hnp.arrays(np.float64, near([(w, n, 3), (w, n, 2)]), elements=floats),
        "corridor_index": hnp.arrays(near([np.int64, np.float64, np.int8]),
                                     near([(w, n), (n,)]), elements=st.integers(-2, k + 2)),
        "status": hnp.arrays(near([np.int64, np.int8]), near([(w, n), (w, n + 1)]),
                             elements=st.integers(-1, len(mjc.STATUS_NAMES) + 1)),
        "obstacle_positions": hnp.arrays(np.float64, near([(w, max(m, 1), 3), (w, 2)]),
                                         elements=floats),
    }


@fuzz(500)
@given(st.data())
def test_set_state_refuses_bad_state_and_changes_nothing(data):
    kind = data.draw(st.sampled_from(sorted(BATCHES)))
    batch = copy.deepcopy(BATCHES[kind])
    worlds = data.draw(st.none() | st.just([1]) | st.just([1, 1]) | st.just([0, 5]) | JUNK)
    w = len(worlds) if isinstance(worlds, list) else batch.num_worlds
    strategies = state_arrays(batch, w)
    names = data.draw(st.lists(st.sampled_from(sorted(strategies)), min_size=1, max_size=3,
                               unique=True))
    kwargs = {name: data.draw(strategies[name] | JUNK) for name in names}
    before = snapshot(batch)
    out = refused_or_accepted(lambda: batch.set_state(worlds=worlds, **kwargs),
                              "worlds", *names)
    if out is None:
        assert_same(snapshot(batch), before)
    else:
        assert all_finite(out)
        assert all_finite(batch.step(np.full((2, 3, 3), 0.5))[0])


# ---------------------------------------------------------------------- files
@fuzz(300)
@given(st.binary(min_size=0, max_size=4096) | st.builds(
    lambda cut, flips, data: bytes(b ^ (255 if i in flips else 0)
                                   for i, b in enumerate(data[:cut])),
    st.integers(0, 4096), st.sets(st.integers(0, 4095), max_size=3),
    st.just(POLICY.read_bytes()[:4096])))
def test_a_damaged_or_random_checkpoint_is_one_line(tmp_path_factory, blob):
    path = tmp_path_factory.mktemp("ckpt") / "policy.pt"
    path.write_bytes(blob)
    with pytest.raises(NotACheckpoint) as err:
        load_checkpoint(path)
    one_clear_error(err.value, str(path))


@fuzz(150)
@given(st.integers(0, 2**31), st.integers(1, 6))
def test_a_flipped_byte_anywhere_in_a_checkpoint_is_refused_or_harmless(tmp_path_factory, seed,
                                                                        count):
    """A byte the loader reads (tensor data, the pickle, a record's name or size) is refused;
    one it never reads (a timestamp in a zip header) may load, with every weight intact."""
    original = load_checkpoint(POLICY)
    raw = bytearray(POLICY.read_bytes())
    rng = np.random.default_rng(seed)
    for i in rng.choice(len(raw), size=count, replace=False):
        raw[i] ^= int(rng.integers(1, 256))
    path = tmp_path_factory.mktemp("flipped") / "policy.pt"
    path.write_bytes(bytes(raw))
    loaded = refused_or_accepted(lambda: load_checkpoint(path), str(path))
    if loaded is not None:
        assert_same(loaded, original)


@fuzz(300)
@given(st.integers(0, 2**31), st.sampled_from(["replace", "delete", "truncate"]))
def test_a_damaged_scene_file_is_one_line_or_a_valid_layout(tmp_path_factory, seed, how):
    text = SCENE.read_text()
    rng = np.random.default_rng(seed)
    i = int(rng.integers(0, len(text)))
    if how == "replace":
        text = text[:i] + str(rng.choice(list("<>\"=/ 0-9.eax"))) + text[i + 1:]
    elif how == "delete":
        text = text[:i] + text[i + int(rng.integers(1, 40)):]
    else:
        text = text[:i]
    folder = tmp_path_factory.mktemp("scene")
    path = folder / "cttc.xml"
    path.write_text(text)
    layout = refused_or_accepted(lambda: read_layout(path), str(path), "scene", "cttc")
    if layout is not None:
        assert len(layout) >= 1


# ---------------------------------------------------------------------- the PettingZoo door
@fuzz(300)
@given(st.one_of(JUNK, st.dictionaries(
    st.sampled_from(["uav_0", "uav_1", "uav_2", "uav_9", "x", 0]),
    st.one_of(JUNK, hnp.arrays(np.float64, st.sampled_from([(3,), (2,), (3, 1)]),
                               elements=FLOATS | st.floats(0, 1))),
    max_size=4), st.fixed_dictionaries({f"uav_{i}": hnp.arrays(
        np.float64, (3,), elements=st.floats(0, 1)) for i in range(3)})))
def test_pettingzoo_step_refuses_bad_actions_and_changes_nothing(actions):
    env = mjc.parallel_env(route="cttc", num_uavs=3)
    env.reset(seed=0)
    before = env.batch.state_dict()
    out = refused_or_accepted(lambda: env.step(actions), "action", "agent", "uav_")
    if out is None:
        assert_same(env.batch.state_dict(), before)
        assert env.agents == ["uav_0", "uav_1", "uav_2"]
    else:
        assert all(all_finite(o) for o in out[0].values())


# ---------------------------------------------------------------------- evaluate
@fuzz(100)
@given(st.fixed_dictionaries({}, optional={
    "route": JUNK, "num_uavs": JUNK, "episodes": JUNK, "mode": JUNK, "seed": JUNK,
    "num_worlds": JUNK, "warmup": JUNK, "cooldown": JUNK}))
def test_evaluate_refuses_bad_arguments_in_one_line(kwargs):
    kwargs.setdefault("episodes", 2)
    if isinstance(kwargs["episodes"], int) and not isinstance(kwargs["episodes"], bool):
        kwargs["episodes"] = max(1, min(kwargs["episodes"], 2)) if kwargs["episodes"] > 0 \
            else kwargs["episodes"]
    result = refused_or_accepted(lambda: mjc.evaluate(mjc.ScriptedPolicy(), **kwargs))
    if result is not None:
        assert 0 <= result.arrival_rate <= 1
