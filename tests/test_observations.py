"""Observations (docs/design.md section 5)."""

import dataclasses

import numpy as np
import pytest

import mjcorridor as mjc
from mjcorridor.batch import ARRIVED, BREACHED
from mjcorridor.config import ObservationConfig
from mjcorridor.observations import TOKEN_SLICES, Others, neighbor_tokens, token_dim
from tests.test_events import batch_with, lane


def test_no_ended_uav_appears_as_a_neighbour():
    batch = mjc.CorridorBatch(1, 4, route="cttc", seed=0)
    obs, _ = batch.reset()
    assert obs["mask"][0].sum(axis=-1).tolist() == [3, 3, 3, 3]
    status = batch.status.copy()
    status[0, 1], status[0, 2] = ARRIVED, BREACHED
    obs = batch.set_state(status=status)
    assert obs["mask"][0, 0].sum() == 1 and obs["mask"][0, 3].sum() == 1
    assert obs["mask"][0, 1].sum() == 0


def test_a_close_uav_in_the_next_corridor_is_seen():
    b = batch_with("cc", np.zeros((2, 3)), np.zeros((2, 3)))
    c = lane(b)
    pos = [c.exit_center - 0.5 * c.direction, c.exit_center + 0.5 * c.direction]
    b = batch_with("cc", pos, np.zeros((2, 3)), index=[0, 1])
    obs = b.observation()
    assert obs["mask"][0, 0, 0] == 1
    # in the observer's standard frame the neighbour is 1.0 ahead along +z
    np.testing.assert_allclose(obs["neighbors"][0, 0, 0, :3] * 6.0, [0, 0, 1.0], atol=1e-6)


def test_padding_rows_are_masked_and_zero():
    batch = mjc.CorridorBatch(1, 3, route="c", seed=0)
    obs, _ = batch.reset()
    assert obs["mask"].shape == (1, 3, 6)
    assert obs["mask"][0, :, 2:].sum() == 0
    assert np.all(obs["neighbors"][0, :, 2:] == 0)


def test_neighbours_are_nearest_first_and_limited():
    cfg = mjc.EnvConfig(observation=mjc.ObservationConfig(max_neighbors=3))
    batch = mjc.CorridorBatch(1, 9, route="c", seed=0, config=cfg)
    obs, _ = batch.reset()
    d = obs["neighbors"][0, :, :, 6]
    assert obs["mask"][0].sum(axis=-1).tolist() == [3] * 9
    assert np.all(np.diff(d, axis=-1) >= 0)
    pos = batch.positions[0]
    true = np.sort(np.linalg.norm(pos[:, None] - pos[None], axis=-1), axis=-1)[:, 1:4] / 6.0
    np.testing.assert_allclose(d, true, atol=1e-6)


def test_permuting_other_uavs_permutes_tokens_only():
    batch = mjc.CorridorBatch(1, 5, route="cttc", seed=3)
    batch.reset()
    for _ in range(10):
        batch.step(np.tile([0.5, 0.1, 0.5], (1, 5, 1)))
    obs = batch.observation()
    perm = np.array([0, 3, 1, 4, 2])
    permuted = batch.set_state(positions=batch.positions[:, perm],
                               velocities=batch.velocities[:, perm],
                               corridor_index=batch.corridor_index[:, perm],
                               status=batch.status[:, perm])
    np.testing.assert_array_equal(permuted["self"][0], obs["self"][0, perm])
    for i in range(5):
        # the same multiset of tokens (sorted by distance; ties are broken by index)
        a = obs["neighbors"][0, perm[i]]
        b = permuted["neighbors"][0, i]
        np.testing.assert_allclose(a[np.lexsort(a.T[::-1])], b[np.lexsort(b.T[::-1])], atol=1e-6)


def test_lookahead_can_be_switched_off():
    on = mjc.CorridorBatch(1, 2, route="ct", seed=0)
    off = mjc.CorridorBatch(1, 2, route="ct", seed=0, config=mjc.EnvConfig(
        observation=dataclasses.replace(mjc.ObservationConfig(), lookahead=False)))
    a, _ = on.reset()
    b, _ = off.reset()
    np.testing.assert_array_equal(a["self"][..., :15], b["self"][..., :15])
    assert np.all(a["self"][0, :, 16] == 1)          # next is a torus
    assert np.all(b["self"][..., 15:] == 0)


def test_observations_do_not_share_memory_between_steps():
    batch = mjc.CorridorBatch(1, 3, route="c", seed=0)
    first, _ = batch.reset()
    kept = first["self"].copy()
    batch.step(np.tile([1.0, 0.0, 0.5], (1, 3, 1)))
    np.testing.assert_array_equal(first["self"], kept)


def test_no_constant_observation_element_over_random_episodes():
    batch = mjc.CorridorBatch(16, 5, route=4, seed=0, auto_reset=True, difficulty=0.5)
    obs, _ = batch.reset()
    policy = mjc.ScriptedPolicy()
    rng = np.random.default_rng(0)
    seen = []
    for _ in range(60):
        obs, *_ = batch.step(np.clip(policy.act(obs) + rng.normal(0, 0.1, (16, 5, 3)), 0, 1))
        seen.append(obs["self"].reshape(-1, obs["self"].shape[-1]))
    seen = np.concatenate(seen)
    varying = seen.std(axis=0) > 0
    # the tube radius r is the same for every corridor (Table I); everything else varies
    # (the next corridor's r too: it is zero on the last corridor)
    assert varying.tolist() == [True] * 8 + [False] + [True] * 11


def plain_tokens(positions, velocities, flying, rotation, cfg, v_max, others):
    """neighbor_tokens with plain loops: per flying observer, every other flying UAV (in
    index order) and every obstacle within the sensing radius, sorted by distance (ties to
    the earlier candidate), the first K, turned into the observer's frame; with
    cfg.obstacle_slots = s, the first s obstacles of that order and the first K - (those)
    of the rest, in that order."""
    b, n = flying.shape
    k, r = cfg.max_neighbors, cfg.sensing_radius
    tokens = np.zeros((b, n, k, token_dim(cfg)), dtype=np.float32)
    mask = np.zeros((b, n, k), dtype=np.int8)
    for w in range(b):
        for i in range(n):
            if not flying[w, i]:
                continue
            candidates = [(positions[w, j], velocities[w, j], 0)
                          for j in range(n) if j != i and flying[w, j]]
            candidates += [(others.positions[w, o], others.velocities[w, o], others.types[o])
                           for o in range(others.positions.shape[1])]
            seen = []
            for index, (p, v, kind) in enumerate(candidates):
                d = np.linalg.norm(p - positions[w, i])
                if d < r:
                    seen.append((d, index, p, v, kind))
            seen.sort(key=lambda c: c[:2])
            reserved = [c for c in seen if c[4] != 0][:cfg.obstacle_slots]
            rest = [c for c in seen if all(c is not r for r in reserved)]
            chosen = sorted(reserved + rest[:k - len(reserved)], key=lambda c: c[:2])
            for slot, (d, _, p, v, kind) in enumerate(chosen):
                token = tokens[w, i, slot]
                token[TOKEN_SLICES["rel_position"]] = rotation[w, i] @ (p - positions[w, i]) / r
                token[TOKEN_SLICES["rel_velocity"]] = (rotation[w, i] @ (v - velocities[w, i])
                                                       / v_max)
                token[TOKEN_SLICES["distance"]] = d / r
                if cfg.token_types:
                    token[TOKEN_SLICES["type"].start + kind] = 1.0
                mask[w, i, slot] = 1
    return tokens, mask


@pytest.mark.parametrize("slots", [0, 1, 2])
@pytest.mark.parametrize("n, m, k, types", [(5, 7, 10, True), (6, 4, 3, True), (3, 5, 6, False),
                                            (1, 3, 2, True), (4, 1, 12, False), (9, 5, 4, True)])
def test_tokens_with_obstacles_equal_a_plain_loop(n, m, k, types, slots):
    """The UAV tokens merged with the obstacles per observer equal one selection from all
    candidates: random states with UAVs and obstacles inside and beyond the sensing radius,
    budgets below and above the candidate count, exact ties (an obstacle on a UAV, two on
    one point) resolved to the earlier candidate; with obstacle slots, the nearest
    obstacles are kept before the UAVs that are nearer than them."""
    cfg = ObservationConfig(max_neighbors=k, token_types=types, obstacle_slots=min(slots, k))
    rng = np.random.default_rng(n * 100 + m * 10 + k)
    b, v_max = 40, 2.0
    spread = np.where(np.arange(b) % 2, 2.5, 8.0)[:, None, None]     # dense and sparse worlds
    positions = spread * rng.uniform(-1, 1, (b, n, 3))
    velocities = rng.normal(0, 1, (b, n, 3))
    obstacle_positions = spread * rng.uniform(-1, 1, (b, m, 3))
    obstacle_positions[:5, 0] = positions[:5, -1]                  # on a UAV: UAV first
    if m > 1:
        obstacle_positions[5:10, 1] = obstacle_positions[5:10, 0]  # two on one point
    others = Others(obstacle_positions, rng.normal(0, 1, (b, m, 3)),
                    rng.integers(1, 3, m))
    flying = rng.random((b, n)) < 0.8
    rotation = np.linalg.qr(rng.normal(size=(b, n, 3, 3)))[0]
    tokens, mask = neighbor_tokens(positions, velocities, flying, rotation, cfg, v_max, others)
    want_tokens, want_mask = plain_tokens(positions, velocities, flying, rotation, cfg, v_max,
                                          others)
    np.testing.assert_array_equal(mask, want_mask)
    np.testing.assert_allclose(tokens, want_tokens, rtol=0, atol=2e-6)
    assert (want_mask.sum(axis=-1) == k).any() or k >= n - 1 + m    # the budget binds
    if types:                                           # obstacles are among the tokens
        assert tokens[..., TOKEN_SLICES["type"].start + 1:].sum() > 0
    if slots and n - 1 > k:             # a full budget: the reserved slots change the tokens
        nearest = neighbor_tokens(positions, velocities, flying, rotation,
                                  dataclasses.replace(cfg, obstacle_slots=0), v_max, others)[0]
        assert not np.array_equal(tokens, nearest)
