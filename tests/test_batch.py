"""The vectorised CorridorBatch against the per-UAV reference loop, and whole-episode
determinism."""

import copy

import numpy as np
import pytest

import mjcorridor as mjc
from mjcorridor.batch import FLYING
from tests.reference import reference_observation, reference_step


def scrambled_batch(seed, num_worlds=6, num_uavs=7):
    """A batch in a random mid-episode state: UAVs spread along their routes, some ended,
    many close to each other so that collisions and liability occur."""
    rng = np.random.default_rng(seed)
    batch = mjc.CorridorBatch(num_worlds, num_uavs, route=4, seed=seed, difficulty=0.6)
    batch.reset()
    routes = batch.routes
    index = rng.integers(0, 4, size=(num_worlds, num_uavs))
    index[:, 1] = index[:, 0]
    s = rng.uniform(0.0, 1.0, size=(num_worlds, num_uavs))
    s[:, 0] = rng.uniform(0.93, 1.0, num_worlds)       # near an exit disc
    pos = np.array([[routes[b].corridors[index[b, i]].centerline(s[b, i])
                     for i in range(num_uavs)] for b in range(num_worlds)])
    pos += rng.normal(scale=0.9, size=pos.shape)
    pos[:, 2] = pos[:, 3] + rng.normal(scale=0.3, size=(num_worlds, 3))  # close pairs
    index[:, 2] = index[:, 3]
    vel = rng.normal(scale=0.8, size=pos.shape)
    status = np.where(rng.random((num_worlds, num_uavs)) < 0.15,
                      rng.integers(1, 5, size=(num_worlds, num_uavs)), FLYING).astype(np.int8)
    batch.set_state(positions=pos, velocities=vel, corridor_index=index, status=status)
    return batch, rng


@pytest.mark.parametrize("seed", range(6))
def test_vectorised_step_equals_reference_loop(seed):
    batch, rng = scrambled_batch(seed)
    cfg = batch.config
    routes = batch.routes
    before = [np.array(x) for x in (batch.positions, batch.velocities, batch.status,
                                    batch.corridor_index)]
    actions = rng.random((batch.num_worlds, batch.num_uavs, 3))
    pos1, vel1, status1, index1, terms, ambiguous = reference_step(routes, *before, actions, cfg)
    assert not ambiguous
    obs, rewards, term, trunc, info = batch.step(actions)
    np.testing.assert_allclose(batch.positions, pos1, atol=1e-12)
    np.testing.assert_allclose(batch.velocities, vel1, atol=1e-12)
    np.testing.assert_array_equal(batch.status, status1)
    np.testing.assert_array_equal(batch.corridor_index, index1)
    for name, value in terms.items():
        np.testing.assert_allclose(info["reward_terms"][name], value, atol=1e-12, err_msg=name)
    np.testing.assert_allclose(rewards, sum(terms.values()), atol=1e-12)
    own, tokens, mask = reference_observation(routes, pos1, vel1, status1, index1, cfg)
    np.testing.assert_allclose(obs["self"], own, atol=1e-5)
    np.testing.assert_array_equal(obs["mask"], mask)
    np.testing.assert_allclose(obs["neighbors"], tokens, atol=1e-5)
    np.testing.assert_array_equal(term, (status1 != FLYING) & (before[2] == FLYING))
    assert not trunc.any()


def test_reference_states_exercise_every_event():
    """The scrambled states used above are not trivial: all events happen across seeds."""
    seen = set()
    for seed in range(6):
        batch, rng = scrambled_batch(seed)
        _, _, _, _, info = batch.step(rng.random((batch.num_worlds, batch.num_uavs, 3)))
        seen |= {name for name, v in info["reward_terms"].items() if np.any(v != 0)}
    assert seen == {"arrival", "exit", "breach", "collision", "time", "liability"}


def run_episode(batch, seed, action_seed, steps=400):
    obs, _ = batch.reset(seed)
    rng = np.random.default_rng(action_seed)
    policy = mjc.ScriptedPolicy(batch.config)
    record = []
    for _ in range(steps):
        act = np.clip(policy.act(obs) + rng.normal(scale=0.05, size=(batch.num_worlds,
                                                                     batch.num_uavs, 3)), 0, 1)
        obs, rew, term, trunc, _ = batch.step(act)
        record.append((obs["self"].copy(), obs["neighbors"].copy(), rew.copy(),
                       batch.status.copy(), batch.positions.copy()))
        if not (batch.status == FLYING).any():
            break
    return record


def test_same_seed_same_actions_identical_whole_episodes():
    a = run_episode(mjc.CorridorBatch(4, 6, route=4), seed=3, action_seed=9)
    b = run_episode(mjc.CorridorBatch(4, 6, route=4), seed=3, action_seed=9)
    assert len(a) == len(b) > 20
    for x, y in zip(a, b, strict=True):
        for u, v in zip(x, y, strict=True):
            np.testing.assert_array_equal(u, v)


def test_different_seeds_give_different_routes():
    b1 = mjc.CorridorBatch(1, 3, route=4)
    b1.reset(seed=1)
    b2 = mjc.CorridorBatch(1, 3, route=4)
    b2.reset(seed=2)
    assert not np.allclose(b1.packed_routes.exit_center, b2.packed_routes.exit_center)


def test_initial_state_is_randomised_and_safe():
    batch = mjc.CorridorBatch(20, 16, route="cttc", seed=0)
    batch.reset()
    pos = batch.positions
    assert not np.allclose(pos[0], pos[1])
    d = np.linalg.norm(pos[:, :, None] - pos[:, None], axis=-1) + np.eye(16) * 10
    assert d.min() > batch.config.limits.d_safe
    assert np.all(batch.velocities == 0)
    first = batch.routes[0].corridors[0]
    assert np.all(first.contains(pos[0]))
    assert np.all(first.progress(pos[0]) < 0.1)


def test_auto_reset_keeps_final_observation():
    batch = mjc.CorridorBatch(3, 2, route="c", seed=0, auto_reset=True)
    batch.reset()
    actions = np.tile([1.0, 0.5, 0.5], (3, 2, 1))          # full thrust sideways: breach
    for _ in range(30):
        obs, rew, term, trunc, info = batch.step(actions)
        if info["done_worlds"].any():
            break
    done = np.flatnonzero(info["done_worlds"])
    assert len(done) and np.all(info["final_status"] != FLYING)
    assert np.all(batch.status[done] == FLYING)              # reset happened
    assert np.all(batch.steps[done] == 0)
    np.testing.assert_array_equal(obs["self"][done], batch.observation()["self"][done])
    # the final observation is the breached state, outside the wall
    assert np.all(info["final_observation"]["self"][..., 13] > 0)


def biased_actions(rng, shape):
    """Random actions with thrust mostly along the flow, so that episodes last a while."""
    a = rng.random(shape)
    a[..., 0] *= 0.3
    a[..., 1] *= 0.1
    return a


def test_kept_corridors_give_the_observation_rebuilt_from_the_state():
    """The corridors and measures kept between steps (updated only for exits and resets)
    give exactly the observation rebuilt from the state arrays, at every step."""
    batch = mjc.CorridorBatch(16, 5, route=4, seed=3, auto_reset=True)
    batch.reset()
    rng = np.random.default_rng(0)
    exits = resets = 0
    for _ in range(150):
        obs, _, _, _, info = batch.step(biased_actions(rng, (16, 5, 3)))
        exits += int(np.count_nonzero(info["reward_terms"]["exit"]))
        resets += int(info["done_worlds"].sum())
        twin = copy.deepcopy(batch)                  # set_state re-derives the caches
        rebuilt = twin.set_state(positions=batch.positions, velocities=batch.velocities,
                                 corridor_index=batch.corridor_index, status=batch.status)
        for name, value in obs.items():
            np.testing.assert_array_equal(value, rebuilt[name], err_msg=name)
    assert exits > 50 and resets > 20


def test_final_observation_is_the_observation_without_reset():
    """A twin batch without auto-reset shows, for each world's first episode, the
    observation that the auto-resetting batch reports as final."""
    kwargs = {"num_worlds": 8, "num_uavs": 4, "route": 3, "seed": 5}
    resetting = mjc.CorridorBatch(**kwargs, auto_reset=True)
    twin = mjc.CorridorBatch(**kwargs)
    resetting.reset(), twin.reset()
    rng = np.random.default_rng(1)
    first_episode = np.ones(8, dtype=bool)
    compared = 0
    for _ in range(200):
        actions = biased_actions(rng, (8, 4, 3))
        _, _, _, _, info = resetting.step(actions)
        seen, _, _, _, _ = twin.step(actions)
        done = np.flatnonzero(info["done_worlds"])
        for row, w in enumerate(done):
            if first_episode[w]:
                for name, value in info["final_observation"].items():
                    np.testing.assert_array_equal(value[row], seen[name][w], err_msg=name)
                compared += 1
        first_episode[done] = False
        if not first_episode.any():
            break
    assert compared == 8


def test_state_is_read_only():
    batch = mjc.CorridorBatch(1, 2)
    batch.reset()
    with pytest.raises(ValueError):
        batch.positions[0, 0, 0] = 1.0


def test_routes_after_a_difficulty_change_are_drawn_at_the_new_difficulty():
    batch = mjc.CorridorBatch(50, 2, route="c", seed=0, difficulty=0.1)
    batch.reset()
    short = batch.packed_routes.length[:, 0].copy()
    assert short.max() <= 5.0 + 15.0 * 0.1
    batch.difficulty = 1.0
    batch.reset()
    assert batch.packed_routes.length[:, 0].max() > 5.0 + 15.0 * 0.5
    with pytest.raises(ValueError, match="difficulty must be in"):
        batch.difficulty = 0.0


def test_reset_of_some_worlds_keeps_the_others_and_refuses_bad_indices():
    batch = mjc.CorridorBatch(num_worlds=4, num_uavs=3, route=2, seed=0)
    batch.reset()
    rng = np.random.default_rng(1)
    for _ in range(3):
        batch.step(rng.random((4, 3, 3)) * [0.3, 0.1, 1.0])
    before = batch.positions.copy()
    batch.reset(worlds=np.array([1, 3]))
    np.testing.assert_array_equal(batch.positions[[0, 2]], before[[0, 2]])
    assert (batch.steps[[1, 3]] == 0).all() and (batch.steps[[0, 2]] == 3).all()
    for bad in ([4], [1, 1], [-1]):
        with pytest.raises(ValueError, match="worlds must be distinct world indices"):
            batch.reset(worlds=np.array(bad))
