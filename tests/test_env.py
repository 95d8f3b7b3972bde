"""The PettingZoo view: API test, equivalence with CorridorBatch, bad input."""

import warnings

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import mjcorridor as mjc


@pytest.mark.parametrize("mode", ["kinematic", "physics"])
def test_parallel_api_test_with_warnings_as_errors(mode):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(mjc.parallel_env(route="cttc", num_uavs=4, seed=0, mode=mode),
                          num_cycles=300)


def test_env_and_batch_give_identical_trajectories():
    env = mjc.parallel_env(route="cttc", num_uavs=5, seed=4)
    batch = mjc.CorridorBatch(1, 5, route="cttc", seed=4)
    env_obs, _ = env.reset()
    obs, _ = batch.reset()
    policy = mjc.ScriptedPolicy()
    rng = np.random.default_rng(0)
    while env.agents:
        act = np.clip(policy.act(obs) + rng.normal(0, 0.1, (1, 5, 3)), 0, 1)
        live = list(env.agents)
        env_obs, env_rew, env_term, env_trunc, infos = env.step(
            {a: act[0, int(a[4:])] for a in live})
        obs, rew, term, trunc, info = batch.step(act)
        for a in live:
            i = int(a[4:])
            np.testing.assert_array_equal(env_obs[a]["self"], obs["self"][0, i])
            np.testing.assert_array_equal(env_obs[a]["neighbors"], obs["neighbors"][0, i])
            assert env_rew[a] == rew[0, i] and env_term[a] == term[0, i]
            assert infos[a]["status"] == mjc.STATUS_NAMES[batch.status[0, i]]
            assert sum(infos[a]["reward_terms"].values()) == pytest.approx(env_rew[a])
        np.testing.assert_array_equal(env.batch.positions, batch.positions)
        assert set(env.agents) == {f"uav_{i}" for i in np.flatnonzero(batch.status[0] == 0)}


def test_spaces_are_built_once():
    env = mjc.parallel_env(num_uavs=3)
    assert env.observation_space("uav_0") is env.observation_space("uav_0")
    assert env.action_space("uav_2") is env.action_space("uav_2")


def snapshot(env):
    b = env.batch
    return [np.array(x) for x in (b.positions, b.velocities, b.status, b.corridor_index,
                                  b.steps)] + [list(env.agents)]


@pytest.mark.parametrize("bad, message", [
    ({"uav_0": [np.nan, 0.5, 0.5]}, "uav_0 in world 0 is not finite"),
    ({"uav_1": [0.5, 1.5, 0.5]}, r"uav_1 in world 0 is outside \[0, 1\]"),
    ({"uav_2": [0.5, 0.5]}, r"uav_2 must have shape \(3,\)"),
    ({"uav_9": [0.5, 0.5, 0.5]}, "unknown agent 'uav_9'"),
])
def test_bad_actions_raise_and_leave_state_unchanged(bad, message):
    env = mjc.parallel_env(num_uavs=3, seed=0)
    env.reset()
    env.step({a: [0.5, 0.2, 0.5] for a in env.agents})
    before = snapshot(env)
    actions = {a: [0.5, 0.2, 0.5] for a in env.agents}
    actions.update(bad)
    with pytest.raises(ValueError, match=message):
        env.step(actions)
    for x, y in zip(before, snapshot(env), strict=True):
        np.testing.assert_array_equal(x, y)


def test_missing_and_ended_agents_are_refused():
    env = mjc.parallel_env(num_uavs=2, seed=0)
    env.reset()
    with pytest.raises(ValueError, match="no action for live agent 'uav_1'"):
        env.step({"uav_0": [0.5, 0.5, 0.5]})


def test_bad_construction_arguments():
    with pytest.raises(ValueError, match="unknown corridor letter 'q'"):
        mjc.parallel_env(route="cqc")
    with pytest.raises(ValueError, match="num_uavs=80 does not fit on the entry disc"):
        mjc.parallel_env(num_uavs=80)
    with pytest.raises(ValueError, match="mode must be one of"):
        mjc.parallel_env(mode="quantum")
    with pytest.raises(ValueError, match="render_mode must be None or one of"):
        mjc.parallel_env(render_mode="video")


@pytest.mark.parametrize("n", [1, 10, 16])
def test_supports_up_to_16_uavs(n):
    env = mjc.parallel_env(num_uavs=n, seed=0)
    obs, _ = env.reset()
    assert len(obs) == n


def test_wrong_batch_action_shape_is_refused():
    batch = mjc.CorridorBatch(2, 3)
    batch.reset()
    with pytest.raises(ValueError, match=r"shape \(2, 3, 3\)"):
        batch.step(np.zeros((2, 3)))


@pytest.mark.gl
@pytest.mark.parametrize("mode", ["kinematic", "physics"])
def test_rgb_array_render_follows_the_route_of_each_episode(mode):
    env = mjc.parallel_env(route=4, num_uavs=3, seed=0, render_mode="rgb_array",
                           render_size=(160, 120), mode=mode)
    env.reset()
    first = env.render()
    assert first.shape == (120, 160, 3) and first.dtype == np.uint8
    env.reset()                                  # a new random route
    second = env.render()
    env.close()
    assert not np.array_equal(first, second)


def test_reset_options_are_ignored():
    """The env takes no reset options; PettingZoo's API test passes some, so they are accepted
    and change nothing."""
    plain, given = (mjc.parallel_env(route=3, num_uavs=3, seed=0) for _ in range(2))
    a, _ = plain.reset(seed=4)
    b, _ = given.reset(seed=4, options={"difficulty": 0.1})
    for agent in a:
        for key in a[agent]:
            np.testing.assert_array_equal(a[agent][key], b[agent][key])
