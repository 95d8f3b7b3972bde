"""The scripted baseline solves the env; evaluate() counts outcomes per UAV."""

import numpy as np
import pytest

import mjcorridor as mjc
from mjcorridor.observations import layout


@pytest.mark.parametrize("n", [5, 10])
def test_scripted_policy_arrives_on_test_cttc(n):
    result = mjc.evaluate(mjc.ScriptedPolicy(), route="cttc", num_uavs=n, episodes=40, seed=0)
    assert result.arrival_rate >= 0.9
    total = (result.arrival_rate + result.collision_rate + result.breach_rate
             + result.timeout_rate)
    assert total == pytest.approx(1.0)
    # cttc is 40 + 2 quarter tori long; at <= 1.5 per step it takes more than 27 steps
    assert 27 < result.mean_travel_time < 200


def test_scripted_policy_on_random_training_routes():
    result = mjc.evaluate(mjc.ScriptedPolicy(), route=4, num_uavs=5, episodes=40, seed=1,
                          test=False)
    assert result.arrival_rate >= 0.9


class Random:
    def __init__(self, seed):
        self.rng = np.random.default_rng(seed)

    def act(self, obs, deterministic=True):
        return self.rng.random(obs["self"].shape[:-1] + (3,))


def test_evaluate_counts_match_a_plain_episode_loop():
    result = mjc.evaluate(Random(0), route="ct", num_uavs=3, episodes=7, seed=5, num_worlds=3)
    # the same episodes, one batch per chunk, counted by hand
    seeds = np.random.SeedSequence(5).generate_state(3)
    policy, statuses = Random(0), []
    for size, s in zip([3, 3, 1], seeds, strict=True):
        batch = mjc.CorridorBatch(size, 3, route="ct", test=True)
        obs, _ = batch.reset(int(s))
        while (batch.status == mjc.FLYING).any():
            obs, *_ = batch.step(policy.act(obs))
        statuses.extend(batch.status.ravel().tolist())
    assert result.breach_rate == statuses.count(mjc.BREACHED) / 21
    assert result.collision_rate == statuses.count(mjc.COLLIDED) / 21
    assert result.episodes == 7


class Recorder(Random):
    """A 'trained' policy that knows its config and layout, like a loaded checkpoint."""

    def __init__(self, config):
        super().__init__(0)
        self.env_config = config
        self.layout = layout(config.observation)
        self.seen = set()

    def act(self, obs, deterministic=True):
        self.seen.add(obs["mask"].shape[-1])
        return super().act(obs, deterministic)


def test_evaluate_flies_a_trained_policy_in_its_own_config_and_refuses_a_mismatch():
    cfg = mjc.EnvConfig(observation=mjc.ObservationConfig(max_neighbors=4))
    policy = Recorder(cfg)
    mjc.evaluate(policy, route="c", num_uavs=3, episodes=2)
    assert policy.seen == {4}
    # without obstacles the policy flies its own layout on any config; with them the
    # config's observation is the env's, and a policy of another layout is refused
    policy.seen.clear()
    mjc.evaluate(policy, route="c", num_uavs=3, episodes=2, config=mjc.EnvConfig())
    assert policy.seen == {4}
    with_obstacles = mjc.EnvConfig(obstacles=mjc.ObstacleConfig(mobile=1))
    with pytest.raises(ValueError, match="max_neighbors=4, the env has 6"):
        mjc.evaluate(policy, route="c", num_uavs=3, episodes=2, config=with_obstacles)


class Overshooting(Random):
    """Returns a thrust fraction of 1.5 (or NaN) for every UAV."""

    def __init__(self, value):
        super().__init__(0)
        self.value = value

    def act(self, obs, deterministic=True):
        actions = super().act(obs, deterministic)
        actions[..., 0] = self.value
        return actions


@pytest.mark.parametrize("value, problem", [(1.5, r"is outside \[0, 1\]"),
                                            (np.nan, "is not finite")])
def test_evaluate_refuses_bad_actions_instead_of_clipping_them(value, problem):
    with pytest.raises(ValueError, match=rf"^policy Overshooting: action of uav_0 in world 0 "
                                         rf"{problem}"):
        mjc.evaluate(Overshooting(value), route="c", num_uavs=2, episodes=2, num_worlds=2)


def test_policies_satisfy_the_policy_protocol():
    assert isinstance(mjc.ScriptedPolicy(), mjc.Policy)
    assert isinstance(Random(0), mjc.Policy)
    assert not isinstance(object(), mjc.Policy)


# ---------------------------------------------------------------- obstacle avoidance

from dataclasses import replace  # noqa: E402

from mjcorridor.observations import TOKEN_DIM  # noqa: E402


class Untyped:
    """ScriptedPolicy fed the tokens without their type flags: it cannot tell obstacles."""

    def __init__(self, config=None):
        self.policy = mjc.ScriptedPolicy(config)

    def act(self, obs, deterministic=True):
        return self.policy.act({**obs, "neighbors": obs["neighbors"][..., :TOKEN_DIM]})


def test_scripted_policy_without_token_types_is_unchanged():
    # the paper's layout: the numbers of the shipped results (before obstacle avoidance)
    result = mjc.evaluate(mjc.ScriptedPolicy(), route="cttc", num_uavs=10, episodes=40,
                          seed=0)
    assert result.arrival_rate == 0.995
    assert result.mean_travel_time == pytest.approx(53.85427135678392, abs=1e-12)


def test_without_obstacle_tokens_the_type_flags_change_nothing():
    cfg = mjc.EnvConfig(observation=mjc.ObservationConfig(token_types=True))
    batch = mjc.CorridorBatch(4, 8, "cttc", config=cfg, test=True)
    obs, _ = batch.reset(2)
    for _ in range(30):
        typed = mjc.ScriptedPolicy(cfg).act(obs)
        np.testing.assert_array_equal(typed, Untyped(cfg).act(obs))
        obs, *_ = batch.step(typed)


def one_uav_facing_a_static_obstacle(policy_class):
    """One UAV at the entry disc centre of a test cylinder, a static point 8 ahead on its
    path; returns the UAV's final status."""
    cfg = replace(mjc.EnvConfig(), obstacles=mjc.ObstacleConfig(static=1))
    batch = mjc.CorridorBatch(1, 1, "c", config=cfg, test=True)
    batch.reset(0)
    packed = batch.packed_routes
    axis = packed.exit_center[0, 0] - packed.entry_center[0, 0]
    ahead = batch.positions[0, 0] + 8.0 * axis / np.linalg.norm(axis)
    obs = batch.set_state(obstacle_positions=ahead[None, None])
    policy = policy_class(cfg)
    while batch.status[0, 0] == mjc.FLYING:
        obs, *_ = batch.step(policy.act(obs))
    return batch.status[0, 0]


def test_scripted_policy_steers_round_a_static_obstacle_it_sees():
    assert one_uav_facing_a_static_obstacle(Untyped) == mjc.OBSTACLE
    assert one_uav_facing_a_static_obstacle(mjc.ScriptedPolicy) == mjc.ARRIVED


def test_scripted_policy_loses_fewer_uavs_to_obstacles_with_type_flags():
    config = mjc.scenario("htransrl-l20").config
    kw = dict(scenario="htransrl-l20", num_uavs=6, episodes=30, seed=4)
    typed = mjc.evaluate(mjc.ScriptedPolicy(config), **kw)
    blind = mjc.evaluate(Untyped(config), **kw)
    assert blind.obstacle_rate > 0.05
    assert typed.obstacle_rate < 0.3 * blind.obstacle_rate
    assert typed.arrival_rate > blind.arrival_rate
