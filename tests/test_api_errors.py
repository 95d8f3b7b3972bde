"""Bad arguments to the public Python API: one-line errors naming what is wrong, found by a
bad-input audit (each used to be an AttributeError deep inside, a silent NaN, or a write
before the refusal)."""

from pathlib import Path

import numpy as np
import pytest

import mjcorridor as mjc
from mjcorridor import scene
from mjcorridor.networks import assign_paths, make_network, network
from mjcorridor.routes import make_route

POLICY = str(Path(__file__).resolve().parents[1] / "assets" / "policies" / "transrl-4.pt")


@pytest.mark.parametrize("call, kind, message", [
    (lambda: mjc.Rewards(arrival=float("nan")), ValueError, "Rewards.arrival must be a finite"),
    (lambda: mjc.Rewards(time="x"), ValueError, "Rewards.time must be a finite number"),
    (lambda: mjc.EnvConfig(limits="x"), ValueError, "EnvConfig.limits must be a Limits"),
    (lambda: mjc.EnvConfig(traffic={"rate": 1}), ValueError,
     "EnvConfig.traffic must be a TrafficConfig"),
    (lambda: mjc.Limits(t_max=2.5), ValueError, "Limits.t_max must be an integer"),
    (lambda: make_route("cttc", rng=None), TypeError, "make_route needs rng=np.random"),
    (lambda: make_network(5, merges=1, rng=0), TypeError, "make_network needs rng="),
    (lambda: assign_paths(network("net-merge"), 3, None), TypeError, "assign_paths needs rng="),
    (lambda: assign_paths("net-merge", 3, np.random.default_rng(0)), TypeError,
     "assign_paths needs a Network"),
    (lambda: mjc.evaluate("scripted"), TypeError, "policy must have act"),
    (lambda: mjc.evaluate(mjc.ScriptedPolicy(), num_worlds=0), ValueError,
     "num_worlds must be >= 1"),
    (lambda: mjc.evaluate(mjc.ScriptedPolicy(), warmup=-1), ValueError,
     r"warmup \(-1\) and cooldown \(0\) must be >= 0"),
    (lambda: mjc.evaluate(mjc.ScriptedPolicy(), seed=-1), ValueError,
     "evaluate: seed must be a non-negative integer or None, got -1"),
    (lambda: mjc.CorridorBatch(num_worlds=1, num_uavs=2, seed=-3), ValueError,
     "CorridorBatch: seed must be a non-negative integer"),
    (lambda: mjc.CorridorBatch(num_worlds=1, num_uavs=2).reset(seed=-2), ValueError,
     "CorridorBatch.reset: seed must be a non-negative integer"),
    (lambda: mjc.CorridorBatch(num_worlds=1, num_uavs=2, seed="a"), TypeError,
     "CorridorBatch: seed must be a non-negative integer or None, got 'a'"),
    (lambda: mjc.CorridorBatch(num_worlds=1, num_uavs=2).reset(seed=1.5), TypeError,
     "CorridorBatch.reset: seed must be a non-negative integer or None, got 1.5"),
    (lambda: mjc.parallel_env(num_uavs=2).reset(seed=True), TypeError,
     "seed must be a non-negative integer or None, got True"),
    (lambda: mjc.evaluate(mjc.ScriptedPolicy(), seed=[3, -1]), ValueError,
     r"evaluate: seed must be a non-negative integer or None, got \[3, -1\]"),
    (lambda: mjc.ScriptedPolicy().act({}), TypeError,
     "ScriptedPolicy.act takes an observation dict with keys self, neighbors, mask"),
    (lambda: mjc.ScriptedPolicy().act(np.zeros(3)), TypeError, "got ndarray"),
    (lambda: mjc.load_policy(POLICY).act({"self": np.zeros(9)}), TypeError,
     r"the policy's act takes an observation dict .* got \['self'\]"),
])
def test_bad_arguments_are_one_line_errors_naming_them(call, kind, message):
    with pytest.raises(kind, match=message) as err:
        call()
    assert "\n" not in str(err.value)


def test_a_seed_of_numpys_other_kinds_still_seeds_a_batch():
    a = mjc.CorridorBatch(num_worlds=1, num_uavs=2, seed=np.int64(5)).reset()[0]["self"]
    b = mjc.CorridorBatch(num_worlds=1, num_uavs=2, seed=np.random.SeedSequence(5)).reset()[0]
    assert np.array_equal(a, b["self"])


def test_a_scene_saved_to_a_directory_writes_nothing(tmp_path):
    route = make_route("cttc", rng=np.random.default_rng(0), test=True)
    target = tmp_path / "scenes"
    target.mkdir()
    for bad in (target, tmp_path / "scene.txt"):
        with pytest.raises(ValueError, match="a scene is saved to a .xml file"):
            scene.save(route, 3, bad)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scenes"]
    assert not any(target.iterdir())
