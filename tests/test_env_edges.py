"""The PettingZoo env at its edges: actions that are not a dict of 3 numbers, and an
``agents`` list that follows the batch's status when the state is set through ``env.batch``."""

import re

import numpy as np
import pytest

import mjcorridor as mjc
from mjcorridor.batch import ARRIVED, COLLIDED, FLYING, TIMEOUT


def snapshot(env) -> list:
    b = env.batch
    return [np.array(x) for x in (b.positions, b.velocities, b.status, b.corridor_index,
                                  b.steps)] + [b.rng.bit_generator.state, list(env.agents)]


def assert_unchanged(before: list, env) -> None:
    for x, y in zip(before, snapshot(env), strict=True):
        if isinstance(x, np.ndarray):
            np.testing.assert_array_equal(x, y)
        else:
            assert x == y


def started(num_uavs: int = 3):
    env = mjc.parallel_env(route="cttc", num_uavs=num_uavs, seed=0, test=True)
    env.reset()
    env.step({a: [0.5, 0.2, 0.5] for a in env.agents})
    return env


def hover(env) -> dict:
    return {a: [0.0, 0.5, 0.5] for a in env.agents}


@pytest.mark.parametrize("actions", [None, [0.5, 0.5, 0.5], "uav_0", np.full((3, 3), 0.5),
                                     (("uav_0", [0.5, 0.5, 0.5]),), 3])
def test_actions_that_are_not_a_dict_are_one_type_error(actions):
    env = started()
    before = snapshot(env)
    with pytest.raises(TypeError, match="actions must be a dict of agent name -> 3 numbers, "
                                        f"got {type(actions).__name__}$") as err:
        env.step(actions)
    assert "\n" not in str(err.value)
    assert_unchanged(before, env)


@pytest.mark.parametrize("action", [None, "abc", {"rho": 0.5}, object(), [[0.5], [0.5, 0.5]]])
def test_an_action_that_is_not_numbers_is_one_type_error_naming_the_agent(action):
    env = started()
    before = snapshot(env)
    actions = hover(env)
    actions["uav_1"] = action
    with pytest.raises(TypeError, match=f"^action of uav_1 must be 3 numbers, got "
                                        f"{type(action).__name__}$"):
        env.step(actions)
    assert_unchanged(before, env)


@pytest.mark.parametrize("action", [[0.5 + 1j, 0.5, 0.5], np.array([True, False, True])],
                         ids=["complex", "boolean"])
def test_a_complex_or_boolean_action_is_refused_not_cast(action):
    """numpy would cast them to floats (complex with only a ComplexWarning): refused, as the
    batch's step refuses them."""
    env = started()
    before = snapshot(env)
    actions = hover(env)
    actions["uav_1"] = action
    with pytest.raises(TypeError, match="^action of uav_1 must be 3 real numbers, got dtype "):
        env.step(actions)
    assert_unchanged(before, env)


@pytest.mark.parametrize("name", [0, ("uav_0",), "UAV_0", "uav_3", None])
def test_unknown_agent_names_of_any_type_are_one_value_error(name):
    env = started()
    before = snapshot(env)
    actions = hover(env)
    actions[name] = [0.5, 0.5, 0.5]
    message = re.escape(f"unknown agent {name!r} (agents are uav_0..uav_2)")
    with pytest.raises(ValueError, match=f"^{message}$"):
        env.step(actions)
    assert_unchanged(before, env)


@pytest.mark.parametrize("code, flag", [(COLLIDED, "terminations"), (ARRIVED, "terminations"),
                                        (TIMEOUT, "truncations")])
def test_an_agent_ended_by_set_state_leaves_agents_at_the_next_step(code, flag):
    env = started()
    status = env.batch.status.copy()
    status[0, 1] = code
    env.batch.set_state(status=status)
    obs, rewards, terminations, truncations, infos = env.step(hover(env))
    assert set(obs) == {"uav_0", "uav_1", "uav_2"}             # reported once more
    ended = {"terminations": terminations, "truncations": truncations}
    assert ended[flag]["uav_1"] and not (terminations["uav_1"] and truncations["uav_1"])
    assert rewards["uav_1"] == 0.0
    assert infos["uav_1"]["status"] == mjc.STATUS_NAMES[code]
    assert env.agents == ["uav_0", "uav_2"]
    assert set(env.agents) == {f"uav_{i}" for i in np.flatnonzero(env.batch.status[0] == FLYING)}
    with pytest.raises(ValueError, match="agent 'uav_1' has ended and takes no action"):
        env.step({**hover(env), "uav_1": [0.5, 0.5, 0.5]})


def test_the_episode_ends_when_set_state_ends_every_agent():
    env = started()
    env.batch.set_state(status=np.full((1, 3), COLLIDED))
    _, _, terminations, truncations, _ = env.step(hover(env))
    assert all(terminations.values()) and not any(truncations.values())
    assert env.agents == []
    with pytest.raises(RuntimeError, match="call reset()"):
        env.step({})
    env.reset()
    assert env.agents == ["uav_0", "uav_1", "uav_2"]


def test_a_uav_set_flying_after_it_left_agents_is_refused():
    env = started()
    status = env.batch.status.copy()
    status[0, 2] = COLLIDED
    env.batch.set_state(status=status)
    env.step(hover(env))
    status[0, 2] = FLYING
    env.batch.set_state(status=status)
    before = snapshot(env)
    with pytest.raises(ValueError, match="^uav_2 flies again after it ended") as err:
        env.step(hover(env))
    assert "\n" not in str(err.value)
    assert_unchanged(before, env)


@pytest.mark.parametrize("name", ["uav_3", 0, None, ["uav_0"]])
def test_the_spaces_of_an_unknown_agent_are_one_value_error(name):
    env = mjc.parallel_env(num_uavs=3)
    message = re.escape(f"unknown agent {name!r} (agents are uav_0..uav_2)")
    for space in (env.observation_space, env.action_space):
        with pytest.raises(ValueError, match=f"^{message}$"):
            space(name)


@pytest.mark.parametrize("size", ["abc", (0, 10), (10.5, 10), (10, 10, 3), (True, 10)])
def test_a_bad_render_size_is_one_value_error_at_construction(size):
    message = re.escape(f"render_size must be (width, height), two integers >= 1, got {size!r}")
    with pytest.raises(ValueError, match=f"^{message}$"):
        mjc.parallel_env(num_uavs=2, render_mode="rgb_array", render_size=size)
