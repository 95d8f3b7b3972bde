"""The vectorised UAV-obstacle geometry behind the tokens and hits: exact distances, crowded
observers with tied obstacles, and UAVs that do not fly (plain loops as the reference)."""

import dataclasses

import numpy as np
import pytest

from mjcorridor.config import ObservationConfig
from mjcorridor.geometry import dot
from mjcorridor.observations import Others, neighbor_tokens
from mjcorridor.obstacles import first_hit_substep, obstacle_hits, squared_distances, worlds_last
from tests.reference import reference_obstacle_hits
from tests.test_observations import plain_tokens


def test_squared_distances_sum_the_coordinates_as_dot_does():
    """Bit for bit what geometry.dot gives for every (UAV, obstacle, world) difference, so
    that an obstacle and a UAV at the same distance tie exactly."""
    rng = np.random.default_rng(0)
    b, n, m = 7, 4, 5
    own, others = rng.normal(0, 3, (b, n, 3)), rng.normal(0, 3, (b, m, 3))
    dist2 = squared_distances(worlds_last(others), worlds_last(own))
    assert dist2.shape == (n, m, b)
    for w in range(b):
        for i in range(n):
            for j in range(m):
                diff = others[w, j] - own[w, i]
                assert dist2[i, j, w] == dot(diff, diff)
    np.testing.assert_array_equal(worlds_last(others, 0.5), 0.5 * others.transpose(2, 1, 0))


@pytest.mark.parametrize("slots", [0, 2, 3])
@pytest.mark.parametrize("k", [3, 6, 12])
def test_crowded_observers_with_tied_obstacles_equal_a_plain_loop(k, slots):
    """Up to all 7 obstacles seen by one observer, with exact ties: three on one point, two
    mirrored about the observer (equal distances, different places), one on a UAV; budgets
    below and above the candidate count, with and without slots kept for obstacles. Ties
    go to the earlier candidate (UAVs first, then obstacles by index)."""
    cfg = ObservationConfig(max_neighbors=k, token_types=True, obstacle_slots=slots)
    rng = np.random.default_rng(k)
    b, n, m, v_max = 30, 4, 7, 2.0
    positions = rng.uniform(-2.0, 2.0, (b, n, 3))
    positions[:, 0] = 0.0                              # observer 0 at the origin
    offsets = rng.uniform(-2.0, 2.0, (b, m, 3))
    obstacle_positions = offsets.copy()
    obstacle_positions[:, 1] = obstacle_positions[:, 4] = obstacle_positions[:, 6]
    obstacle_positions[:, 2] = -obstacle_positions[:, 5]             # mirrored: a tie
    obstacle_positions[::3, 3] = positions[::3, 2]                   # on a UAV: the UAV first
    others = Others(obstacle_positions, rng.normal(0, 1, (b, m, 3)), np.array([1] * 4 + [2] * 3))
    flying = rng.random((b, n)) < 0.85
    flying[:, 0] = True
    rotation = np.linalg.qr(rng.normal(size=(b, n, 3, 3)))[0]
    velocities = rng.normal(0, 1, (b, n, 3))
    tokens, mask = neighbor_tokens(positions, velocities, flying, rotation, cfg, v_max, others)
    want_tokens, want_mask = plain_tokens(positions, velocities, flying, rotation, cfg, v_max,
                                          others)
    np.testing.assert_array_equal(mask, want_mask)
    np.testing.assert_allclose(tokens, want_tokens, rtol=0, atol=2e-6)
    # observer 0 sees every flying UAV and all 7 obstacles: the budget or all of them
    assert np.linalg.norm(obstacle_positions, axis=-1).max() < cfg.sensing_radius
    np.testing.assert_array_equal(mask[:, 0].sum(axis=-1),
                                  np.minimum(k, flying[:, 1:].sum(axis=1) + m))


def test_uavs_that_do_not_fly_never_hit_and_change_no_hits_whatever_their_path():
    """A grounded UAV's path may hold anything (on an obstacle, parked far away, NaN): it
    is never hit, and neither the prefilter's bound nor the other UAVs' hits change."""
    rng = np.random.default_rng(3)
    b, n, m, steps = 16, 5, 6, 3
    uav_path = rng.uniform(-3, 3, (b, n, 3)) + np.cumsum(np.concatenate(
        [np.zeros((1, b, n, 3)), rng.normal(0, 0.4, (steps, b, n, 3))]), axis=0)
    obstacle_path = rng.uniform(-3, 3, (b, m, 3)) + np.cumsum(np.concatenate(
        [np.zeros((1, b, m, 3)), rng.normal(0, 0.3, (steps, b, m, 3))]), axis=0)
    flying = rng.random((b, n)) < 0.7
    hits = obstacle_hits(uav_path, flying, obstacle_path, 0.8)
    substep = first_hit_substep(uav_path, flying, obstacle_path, 0.8)
    want = reference_obstacle_hits(uav_path, flying, obstacle_path, 0.8)
    assert not want[4] and 0 < want[0].sum() < flying.sum()
    np.testing.assert_array_equal(hits.pairs, want[3])
    np.testing.assert_array_equal(substep, want[1])
    on_obstacle = np.broadcast_to(obstacle_path[:, :, :1], uav_path.shape)
    for junk in (None, 1e6, 1e300, np.nan):
        grounded = uav_path.copy()
        if junk is None:
            grounded[:, ~flying] = on_obstacle[:, ~flying]
        else:
            grounded[:, ~flying] = junk
            grounded[-1, ~flying] = -junk
        again = obstacle_hits(grounded, flying, obstacle_path, 0.8)
        np.testing.assert_array_equal(again.pairs, hits.pairs)
        np.testing.assert_array_equal(again.substep, hits.substep)
        np.testing.assert_array_equal(
            first_hit_substep(grounded, flying, obstacle_path, 0.8), substep)


@pytest.mark.parametrize("slots", [-1, 11, 1.5, True])
def test_bad_obstacle_slots_name_the_field(slots):
    with pytest.raises(ValueError, match=r"ObservationConfig.obstacle_slots must be an integer "
                                         r"in \[0, max_neighbors=10\]") as err:
        ObservationConfig(max_neighbors=10, obstacle_slots=slots)
    assert "\n" not in str(err.value)


def test_a_crowd_hides_no_obstacle_within_the_sensing_radius_from_the_reserved_slots():
    """36 UAVs on htransrl-l21, whose budget of 10 the crowd fills: with the scenario's 3
    obstacle slots every flying UAV has a token for each of its min(3, seen) nearest
    obstacles (nearest first otherwise: most of them were hidden), in distance order."""
    from mjcorridor.batch import FLYING, CorridorBatch
    from mjcorridor.observations import TOKEN_SLICES
    from mjcorridor.policies import ScriptedPolicy
    from mjcorridor.scenarios import scenario

    preset = scenario("htransrl-l21")
    cfg = preset.config.observation
    assert cfg.obstacle_slots == 3 and cfg.max_neighbors == 10
    nearest_first = dataclasses.replace(
        preset.config, observation=dataclasses.replace(cfg, obstacle_slots=0))
    batches = [CorridorBatch(8, 36, preset.route, config=c, test=True)
               for c in (preset.config, nearest_first)]
    observed = [batch.reset(5)[0] for batch in batches]
    policy = ScriptedPolicy(preset.config)
    hidden_without, checked = 0, 0
    for _ in range(30):
        batch = batches[0]
        flying = batch.status == FLYING
        d = np.linalg.norm(batch.positions[:, :, None] - batch.obstacle_positions[:, None],
                           axis=-1)
        within = np.where(d < cfg.sensing_radius, d, np.inf)
        for obs, counted in zip(observed, (True, False), strict=True):
            is_obstacle = (obs["neighbors"][..., TOKEN_SLICES["type"]][..., 1:].sum(-1) > 0)
            tokens_d = obs["neighbors"][..., TOKEN_SLICES["distance"]][..., 0] * cfg.sensing_radius
            for w, i in zip(*np.nonzero(flying), strict=True):
                want = np.sort(within[w, i][np.isfinite(within[w, i])])[:3]
                got = np.sort(tokens_d[w, i][is_obstacle[w, i] & (obs["mask"][w, i] == 1)])[:3]
                if counted:
                    checked += len(want)
                    np.testing.assert_allclose(got[:len(want)], want, atol=1e-5)
                    real = tokens_d[w, i][obs["mask"][w, i] == 1]
                    assert np.all(np.diff(real) >= 0)             # still nearest first
                else:
                    gap = np.abs(want[:, None] - got[None, :]).min(axis=1, initial=np.inf)
                    hidden_without += int((gap > 1e-5).sum())
        actions = policy.act(observed[0])
        observed = [batch.step(actions)[0] for batch in batches]
    assert checked > 500 and hidden_without > 0.2 * checked
