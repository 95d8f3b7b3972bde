"""Events and rewards of DESIGN section 5, on hand-built states."""

import numpy as np
import pytest

import mjcorridor as mjc
from mjcorridor.batch import ARRIVED, BREACHED, COLLIDED, FLYING, TIMEOUT
from mjcorridor.kinematics import acceleration_to_action

COAST = [0.0, 0.5, 0.5]          # zero acceleration


def batch_with(route, pos, vel, index=None, config=None):
    """A one-world batch with UAVs placed at `pos` (N, 3) moving at `vel`."""
    n = len(pos)
    batch = mjc.CorridorBatch(1, n, route=route, seed=0, test=True, config=config)
    batch.reset()
    batch._pos[0], batch._vel[0] = pos, vel
    if index is not None:
        batch._index[0] = index
    batch._obs = batch._observe()
    return batch


def step(batch, actions=None):
    n = batch.num_uavs
    actions = np.tile(COAST, (batch.num_worlds, n, 1)) if actions is None else actions
    return batch.step(actions)


def lane(batch, k=0):
    return batch.routes[0].corridors[k]


def test_uavs_passing_through_each_other_within_a_step_collide():
    b = batch_with("c", np.zeros((2, 3)), np.zeros((2, 3)))
    c = lane(b)
    mid = c.centerline(0.5)
    # head-on, 1.4 apart before and after the step (far beyond d_safe), crossing in between
    pos = np.array([mid - [0.7, 0, 0], mid + [0.7, 0, 0]])
    vel = np.array([[1.4, 0, 0], [-1.4, 0, 0]])
    b = batch_with("c", pos, vel)
    assert np.linalg.norm(np.diff(pos + vel, axis=0)) > 1.0
    _, rew, term, _, info = step(b)
    assert b.status[0].tolist() == [COLLIDED, COLLIDED]
    assert term[0].all()
    assert info["reward_terms"]["collision"][0].tolist() == [-80, -80]


def test_leaving_through_the_entry_cap_breaches():
    b = batch_with("c", np.zeros((1, 3)), np.zeros((1, 3)))
    c = lane(b)
    b = batch_with("c", [c.entry_center + 0.2 * c.direction], [-0.5 * c.direction])
    _, rew, term, _, info = step(b)
    assert b.status[0, 0] == BREACHED and term[0, 0]
    assert rew[0, 0] == pytest.approx(-140.2)


def test_probe_both_sides_of_the_wall():
    b = batch_with("c", np.zeros((1, 3)), np.zeros((1, 3)))
    c = lane(b)
    side = c.rotation[0]
    mid = c.centerline(0.5)
    for eps, expected in ((-1e-6, FLYING), (1e-6, BREACHED)):
        start = mid + (c.radius - 0.5) * side
        b = batch_with("c", [start], [(0.5 + eps) * side])
        step(b)
        assert b.status[0, 0] == expected


def test_exit_crossing_switches_corridor_with_plus_40():
    b = batch_with("cc", np.zeros((1, 3)), np.zeros((1, 3)))
    c = lane(b)
    b = batch_with("cc", [c.exit_center - 0.3 * c.direction], [1.0 * c.direction])
    _, rew, term, _, info = step(b)
    assert b.corridor_index[0, 0] == 1 and b.status[0, 0] == FLYING and not term[0, 0]
    assert info["reward_terms"]["exit"][0, 0] == 40
    assert rew[0, 0] == pytest.approx(40 - 0.2)


def test_final_exit_gives_160_and_the_uav_leaves():
    b = batch_with("c", np.zeros((2, 3)), np.zeros((2, 3)))
    c = lane(b)
    side = c.rotation[0]
    b = batch_with("c", [c.exit_center - 0.3 * c.direction, c.exit_center - 1.3 * c.direction
                         + 0.25 * side], [c.direction, c.direction * 1.5])
    _, rew, term, _, info = step(b)
    assert b.status[0, 0] == ARRIVED and term[0, 0] and rew[0, 0] == pytest.approx(159.8)
    assert info["reward_terms"]["exit"][0, 0] == 0          # the final exit is the arrival
    # the arrived UAV is gone: the second passes through its last position without colliding
    obs, rew, *_ = step(b)
    assert b.status[0, 1] == ARRIVED
    assert obs["mask"][0].sum() == 0


def test_liability_goes_only_to_flying_others_and_not_winners():
    b = batch_with("c", np.zeros((5, 3)), np.zeros((5, 3)))
    c = lane(b)
    mid, side = c.centerline(0.5), c.rotation[0]
    pos = np.array([mid, mid + 0.3 * side, mid - 1.2 * side, c.exit_center - 0.2 * c.direction,
                    mid + 1.2 * side])
    vel = np.zeros((5, 3))
    vel[3] = c.direction
    b = batch_with("c", pos, vel)
    b._status[0, 4] = BREACHED                              # already ended before this step
    _, rew, _, _, info = step(b)
    liab = info["reward_terms"]["liability"][0]
    assert b.status[0].tolist() == [COLLIDED, COLLIDED, FLYING, ARRIVED, BREACHED]
    assert liab.tolist() == [0, 0, -10, 0, 0]
    assert rew[0, 4] == 0                                   # an ended UAV gets nothing


def test_collision_takes_precedence_over_arrival():
    b = batch_with("c", np.zeros((2, 3)), np.zeros((2, 3)))
    c = lane(b)
    side = c.rotation[0]
    start = c.exit_center - 0.3 * c.direction
    b = batch_with("c", [start, start + 0.3 * side], [c.direction, c.direction])
    _, rew, *_ = step(b)
    assert b.status[0].tolist() == [COLLIDED, COLLIDED]
    assert rew[0].tolist() == [pytest.approx(-80.2)] * 2


def test_t_max_is_truncation_not_termination():
    cfg = mjc.EnvConfig(limits=mjc.Limits(t_max=5))
    batch = mjc.CorridorBatch(2, 3, route="c", seed=0, config=cfg)
    batch.reset()
    for t in range(5):
        _, rew, term, trunc, info = step(batch)
        assert not term.any()
        assert trunc.all() == (t == 4)
    assert np.all(batch.status == TIMEOUT)
    assert np.all(rew == pytest.approx(-0.2))               # the last step is charged too
    assert info["done_worlds"].all()


def test_reward_is_the_sum_of_its_terms_over_an_episode():
    batch = mjc.CorridorBatch(8, 6, route="cttc", seed=1)
    obs, _ = batch.reset()
    policy = mjc.ScriptedPolicy()
    rng = np.random.default_rng(0)
    events = set()
    while (batch.status == FLYING).any():
        act = np.clip(policy.act(obs) + rng.normal(scale=0.2, size=(8, 6, 3)), 0, 1)
        obs, rew, _, _, info = batch.step(act)
        terms = info["reward_terms"]
        np.testing.assert_array_equal(rew, sum(terms.values()))
        events |= {k for k, v in terms.items() if np.any(v)}
    assert {"time", "exit"} <= events


def test_scripted_actions_respect_the_speed_and_acceleration_limits():
    batch = mjc.CorridorBatch(4, 5, route="cttc", seed=2, test=True)
    obs, _ = batch.reset()
    policy = mjc.ScriptedPolicy()
    prev = batch.velocities.copy()
    while (batch.status == FLYING).any():
        flying = batch.status == FLYING
        obs, *_ = batch.step(policy.act(obs))
        dv = np.linalg.norm(batch.velocities - prev, axis=-1)[flying]
        assert dv.max() <= 0.3 + 1e-12
        assert np.linalg.norm(batch.velocities, axis=-1).max() <= 1.5 + 1e-12
        prev = batch.velocities.copy()


def test_action_helper_round_trip_matches_direction():
    """acceleration_to_action gives the action whose acceleration points where asked."""
    a = acceleration_to_action(np.array([0.0, -0.2, 0.0]), 0.3)
    b = batch_with("c", np.zeros((1, 3)), np.zeros((1, 3)))
    c = lane(b)
    start = c.centerline(0.5)
    b = batch_with("c", [start], [np.zeros(3)])
    b.step(a[None, None])
    np.testing.assert_allclose(c.to_standard_vectors(b.velocities[0, 0]), [0, -0.2, 0],
                               atol=1e-12)
