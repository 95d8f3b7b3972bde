"""Obstacles in CorridorBatch and the env: swept hits end UAVs, tokens, determinism, the
PettingZoo contract, scenarios, and every existing result unchanged without obstacles."""

import dataclasses
import warnings
from pathlib import Path

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import mjcorridor as mjc
from mjcorridor.batch import FLYING, OBSTACLE, CorridorBatch
from mjcorridor.observations import TOKEN_SLICES, token_dim
from mjcorridor.obstacles import MOBILE, STATIC
from mjcorridor.rewards import TERMS

ROOT = Path(__file__).parents[1]
ONE_STATIC = mjc.EnvConfig(obstacles=mjc.ObstacleConfig(static=1))


def flying_straight(config=ONE_STATIC, uavs=1):
    """One world on a single 20-long cylinder, UAVs at full speed along it."""
    batch = CorridorBatch(1, uavs, "c", config=config, seed=0, test=True)
    batch.reset()
    axis = batch.packed_routes.rotation[0, 0, 2]
    start = batch.packed_routes.entry_center[0, 0] + 3.0 * axis
    lateral = batch.packed_routes.rotation[0, 0, 0]
    pos = start + np.arange(uavs)[:, None] * 1.0 * lateral
    batch.set_state(positions=pos[None], velocities=np.tile(1.5 * axis, (1, uavs, 1)))
    return batch, start, axis, lateral


def coast(batch):
    """Actions that keep the velocity (zero acceleration)."""
    return np.zeros((batch.num_worlds, batch.num_uavs, 3))


def test_swept_hit_inside_one_step_ends_the_uav_with_obstacle():
    batch, start, axis, lateral = flying_straight()
    # the step goes from start to start + 1.5 axis: the obstacle sits at its middle, 0.3 aside
    batch.set_state(obstacle_positions=(start + 0.75 * axis + 0.3 * lateral)[None, None])
    assert np.linalg.norm(batch.obstacle_positions[0, 0] - start) > 0.4   # ends far apart
    _, rewards, terminated, truncated, info = batch.step(coast(batch))
    assert batch.status[0, 0] == OBSTACLE and terminated[0, 0] and not truncated[0, 0]
    assert info["reward_terms"]["obstacle"][0, 0] == mjc.Rewards().obstacle
    assert rewards[0, 0] == pytest.approx(mjc.Rewards().obstacle + mjc.Rewards().time)
    assert mjc.STATUS_NAMES[OBSTACLE] == "obstacle"


def test_a_miss_by_d_safe_plus_eps_is_no_hit():
    batch, start, axis, lateral = flying_straight()
    d_safe = batch.config.limits.d_safe
    batch.set_state(obstacle_positions=(start + 0.75 * axis + (d_safe + 1e-6) * lateral)[None,
                                                                                          None])
    batch.step(coast(batch))
    assert batch.status[0, 0] == FLYING


def test_obstacle_radius_widens_the_hit():
    config = dataclasses.replace(ONE_STATIC, obstacles=mjc.ObstacleConfig(static=1, radius=0.5))
    batch, start, axis, lateral = flying_straight(config)
    batch.set_state(obstacle_positions=(start + 0.75 * axis + 0.8 * lateral)[None, None])
    batch.step(coast(batch))
    assert batch.status[0, 0] == OBSTACLE


def test_collision_comes_before_an_obstacle_hit_on_the_same_step():
    batch, start, axis, lateral = flying_straight(uavs=2)
    # uav_1 flies 1.0 aside; make both converge onto the obstacle: uav_1 moves towards uav_0
    vel = np.stack([1.5 * axis, 1.5 * axis - 1.0 * lateral])[None]
    batch.set_state(velocities=vel,
                    obstacle_positions=(start + 0.75 * axis + 0.3 * lateral)[None, None])
    _, _, _, _, info = batch.step(coast(batch))
    assert batch.status[0, 0] == mjc.COLLIDED and batch.status[0, 1] == mjc.COLLIDED
    assert info["reward_terms"]["obstacle"].sum() == 0


def test_obstacle_tokens_carry_type_relative_position_and_velocity():
    config = mjc.EnvConfig(obstacles=mjc.ObstacleConfig(static=1, mobile=1))
    batch = CorridorBatch(1, 1, "c", config=config, seed=0, test=True)
    batch.reset()
    rot = batch.packed_routes.rotation[0, 0]
    me = batch.positions[0, 0]
    near = me + np.array([1.0, 2.0, 0.5])
    far = me + np.array([0.0, 0.0, 7.0])          # beyond the sensing radius 6
    obs = batch.set_state(obstacle_positions=np.stack([near, far])[None])
    cfg = config.observation
    assert obs["neighbors"].shape == (1, 1, cfg.max_neighbors, token_dim(cfg))
    assert obs["mask"][0, 0].tolist() == [1] + [0] * (cfg.max_neighbors - 1)
    token = obs["neighbors"][0, 0, 0]
    np.testing.assert_allclose(token[TOKEN_SLICES["rel_position"]],
                               rot @ (near - me) / cfg.sensing_radius, atol=1e-6)
    np.testing.assert_allclose(token[TOKEN_SLICES["rel_velocity"]], 0.0, atol=1e-7)  # static
    np.testing.assert_allclose(token[TOKEN_SLICES["distance"]],
                               np.linalg.norm(near - me) / cfg.sensing_radius, atol=1e-6)
    assert token[TOKEN_SLICES["type"]].tolist() == [0.0, 1.0, 0.0]
    # now the mobile one near, the static one far: type flag and velocity follow
    obs = batch.set_state(obstacle_positions=np.stack([far, near])[None])
    token = obs["neighbors"][0, 0, 0]
    assert token[TOKEN_SLICES["type"]].tolist() == [0.0, 0.0, 1.0]
    v = batch.obstacle_velocities[0, 1]
    assert np.linalg.norm(v) > 0
    np.testing.assert_allclose(token[TOKEN_SLICES["rel_velocity"]],
                               rot @ (v - batch.velocities[0, 0]) / batch.config.limits.v_max,
                               atol=1e-6)


def test_permuting_obstacles_permutes_tokens_only():
    """Static obstacles (no velocity of their own) in another order: the same token set, the
    same nearest-first order, so identical tokens."""
    config = mjc.EnvConfig(observation=mjc.ObservationConfig(max_neighbors=12),
                           obstacles=mjc.ObstacleConfig(static=7))
    rng = np.random.default_rng(0)
    perm = rng.permutation(7)
    seen = []
    for order in (np.arange(7), perm):
        batch = CorridorBatch(2, 6, "cttcttc", config=config, seed=1, test=True)
        batch.reset()
        points = batch.positions[:, :1] + np.random.default_rng(3).uniform(-3, 3, (2, 7, 3))
        seen.append(batch.set_state(obstacle_positions=points[:, order]))
    types = seen[0]["neighbors"][..., TOKEN_SLICES["type"]]
    assert (types[..., 1] > 0).sum() > 10          # obstacles are among the tokens
    for key in ("neighbors", "mask"):
        np.testing.assert_array_equal(seen[0][key], seen[1][key])


def test_no_obstacles_no_type_flags_and_the_old_token_width():
    batch = CorridorBatch(3, 5, "cttc", seed=0)
    obs, _ = batch.reset()
    assert obs["neighbors"].shape[-1] == 7 and batch.obstacle_positions.shape == (3, 0, 3)


def run(mode, config, seed=5, steps=None):
    batch = CorridorBatch(4, 9, "cttcttc", mode=mode, config=config, seed=seed, test=True)
    obs, _ = batch.reset()
    policy = mjc.ScriptedPolicy(config)
    trace = []
    while (batch.status == FLYING).any() and (steps is None or len(trace) < steps):
        obs, rewards, *_ = batch.step(policy.act(obs))
        trace.append((batch.positions.copy(), batch.obstacle_positions.copy(), rewards.copy(),
                      batch.status.copy()))
    return trace


@pytest.mark.parametrize("mode", ["kinematic", "physics"])
def test_whole_episodes_with_obstacles_are_deterministic(mode):
    config = mjc.scenario("htransrl-l20").config
    steps = None if mode == "kinematic" else 40
    a, b = run(mode, config, steps=steps), run(mode, config, steps=steps)
    assert len(a) == len(b) and len(a) > 20
    for x, y in zip(a, b, strict=True):
        for u, v in zip(x, y, strict=True):
            np.testing.assert_array_equal(u, v)
    c = run(mode, config, seed=6, steps=steps)
    assert not np.array_equal(a[0][1], c[0][1])        # another seed: other obstacles
    mobile = mjc.scenario("htransrl-l20").config.obstacles.static
    assert not np.array_equal(a[0][1][:, mobile:], a[-1][1][:, mobile:])   # mobile ones move


@pytest.mark.parametrize("mode", ["kinematic", "physics"])
def test_parallel_api_with_obstacles(mode):
    env = mjc.parallel_env(scenario="htransrl-l20", num_uavs=6, mode=mode, seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(env, num_cycles=60)


def test_scenarios_are_documented_and_fit_36_uavs():
    for name, preset in mjc.SCENARIOS.items():
        assert preset.description and preset.source
        if name.startswith("htransrl-l"):
            batch = CorridorBatch(2, 36, scenario=name, seed=0)
            batch.reset()
            assert batch.obstacle_kinds.tolist() == [STATIC] * 4 + [MOBILE] * 3
            gaps = np.linalg.norm(batch.positions[:, :, None] - batch.positions[:, None], axis=-1)
            assert (gaps + np.eye(36) * 9 > batch.config.limits.d_safe).all()
    assert mjc.scenario("htransrl-l21").route == "cttcttcttc"


def test_bad_input_is_refused_in_one_line():
    for bad, match in ((dict(static=-1), "static"), (dict(mobile=2, speed_min=3.0),
                                                       "speed_min"),
                       (dict(radius=-0.1), "radius")):
        with pytest.raises(ValueError, match=match):
            mjc.ObstacleConfig(**bad)
    with pytest.raises(ValueError, match="unknown scenario 'htransrl-l99'"):
        CorridorBatch(1, 5, scenario="htransrl-l99")
    with pytest.raises(ValueError, match="do not also give route"):
        CorridorBatch(1, 5, route="cttc", scenario="paper")
    batch, start, *_ = flying_straight()
    before = batch.obstacle_positions.copy()
    with pytest.raises(ValueError, match="obstacle_positions must be finite: obstacle_0"):
        batch.set_state(obstacle_positions=np.full((1, 1, 3), np.nan))
    with pytest.raises(ValueError, match=r"obstacle_positions must have shape \(1, 1, 3\)"):
        batch.set_state(obstacle_positions=np.zeros((1, 2, 3)))
    np.testing.assert_array_equal(batch.obstacle_positions, before)
    plain = CorridorBatch(1, 2, "c", seed=0)
    plain.reset()
    with pytest.raises(ValueError, match="has no obstacles"):
        plain.set_state(obstacle_positions=np.zeros((1, 1, 3)))


def test_state_dict_round_trip_with_obstacles():
    config = mjc.scenario("htransrl-l20").config
    a = CorridorBatch(3, 6, "cttcttc", config=config, seed=2, test=True, auto_reset=True)
    a.reset()
    rng = np.random.default_rng(0)
    for _ in range(5):
        a.step(rng.random((3, 6, 3)))
    b = CorridorBatch(3, 6, "cttcttc", config=config, seed=99, test=True, auto_reset=True)
    b.load_state_dict(a.state_dict())
    actions = rng.random((30, 3, 6, 3))
    for step in actions:
        oa, ra, *_ = a.step(step)
        ob, rb, *_ = b.step(step)
        np.testing.assert_array_equal(ra, rb)
        np.testing.assert_array_equal(a.obstacle_positions, b.obstacle_positions)
        for key in oa:
            np.testing.assert_array_equal(oa[key], ob[key])


def test_pooled_obstacles_fit_their_routes_and_survive_a_state_round_trip():
    """Random routes come from a pool with their obstacles: after resets every static
    obstacle lies in its corridor of its world's current route beyond the clearance, and a
    batch loaded from a state dict draws the same ones as the original."""
    config = mjc.scenario("htransrl-train").config
    a = CorridorBatch(4, 5, 4, config=config, seed=3, auto_reset=True)
    a.reset()
    rng = np.random.default_rng(1)
    actions = rng.random((80, 4, 5, 3))
    for step in actions[:10]:
        a.step(step)
    b = CorridorBatch(4, 5, 4, config=config, seed=50, auto_reset=True)
    b.load_state_dict(a.state_dict())
    resets = 0
    for step in actions[10:]:
        _, ra, *_, info = a.step(step)
        _, rb, *_ = b.step(step)
        resets += info["done_worlds"].sum()
        np.testing.assert_array_equal(ra, rb)
        np.testing.assert_array_equal(a.obstacle_positions, b.obstacle_positions)
    assert resets > 0
    obstacles = config.obstacles
    origin = a.packed_routes.entry_center[:, 0]
    for w in range(4):
        route = a.packed_routes.route(w)
        for j in range(obstacles.static):
            home = a._obstacles.home[w, j]
            assert route.corridors[a._obstacles.corridor[w, j]].contains(home)
            assert np.linalg.norm(home - origin[w]) >= obstacles.clearance


def test_shipped_transrl4_scores_as_before_on_the_paper_route():
    """TransRL-4 on cttc, N=5, 500 test episodes, seed 0 gave arrival 0.9932 (collision
    0.0024, breach 0.0044) before obstacles existed; the same episodes give the same now."""
    policy = mjc.load_policy(ROOT / "assets" / "policies" / "transrl-4.pt")
    result = mjc.evaluate(policy, scenario="paper", num_uavs=5, episodes=500, seed=0)
    assert (result.arrival_rate, result.collision_rate, result.breach_rate) == (
        0.9932, 0.0024, 0.0044)
    assert result.obstacle_rate == 0.0 and "obstacle" in TERMS


def test_a_policy_trained_without_obstacles_is_refused_in_an_obstacle_env():
    policy = mjc.load_policy(ROOT / "assets" / "policies" / "transrl-4.pt")
    with pytest.raises(ValueError, match="checkpoint was trained with"):
        mjc.evaluate(policy, scenario="htransrl-l20", num_uavs=6, episodes=1)
