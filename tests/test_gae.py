"""The vectorised GAE of the trainer equals a plain loop over each UAV's trajectories."""

import numpy as np
import pytest

from mjcorridor.training.ppo import compute_gae

GAMMA, LAM = 0.99, 0.95


def synthetic_rollout(rng: np.random.Generator, t: int = 40, w: int = 3, n: int = 4):
    """Worlds whose UAVs end at different steps (terminated or truncated) and restart together
    once all have ended, as CorridorBatch with auto_reset does."""
    shape = (t, w, n)
    active, term, trunc = (np.zeros(shape, bool) for _ in range(3))
    flying = np.ones((w, n), bool)
    for s in range(t):
        active[s] = flying
        ends = flying & (rng.random((w, n)) < 0.2)
        truncated = ends & (rng.random((w, n)) < 0.3)
        term[s], trunc[s] = ends & ~truncated, truncated
        flying &= ~ends
        flying[~flying.any(axis=1)] = True  # a world whose UAVs all ended is reset
    rewards = rng.normal(size=shape) * active
    values = rng.normal(size=shape) * active
    final_values = rng.normal(size=shape) * trunc
    return rewards, values, active, term, trunc, final_values, rng.normal(size=(w, n))


def reference_gae(rewards, values, active, term, trunc, final_values, next_values):
    """Split every UAV's steps into trajectories and run the textbook recursion on each."""
    adv = np.zeros_like(rewards)
    t_len, w_len, n_len = rewards.shape
    for w in range(w_len):
        for i in range(n_len):
            steps = [s for s in range(t_len) if active[s, w, i]]
            segments, current = [], []
            for s in steps:
                current.append(s)
                if term[s, w, i] or trunc[s, w, i]:
                    segments.append(current)
                    current = []
            if current:
                segments.append(current)
            for seg in segments:
                end = seg[-1]
                if term[end, w, i]:
                    bootstrap = 0.0
                elif trunc[end, w, i]:
                    bootstrap = final_values[end, w, i]
                else:
                    assert end == t_len - 1, "an unfinished trajectory reaches the rollout end"
                    bootstrap = next_values[w, i]
                gae = 0.0
                for j in reversed(range(len(seg))):
                    s = seg[j]
                    nv = bootstrap if j == len(seg) - 1 else values[seg[j + 1], w, i]
                    gae = rewards[s, w, i] + GAMMA * nv - values[s, w, i] + GAMMA * LAM * gae
                    adv[s, w, i] = gae
    return adv


@pytest.mark.parametrize("seed", range(5))
def test_vectorised_gae_equals_per_trajectory_loop(seed):
    data = synthetic_rollout(np.random.default_rng(seed))
    adv, ret = compute_gae(*data, GAMMA, LAM)
    expected = reference_gae(*data)
    np.testing.assert_allclose(adv, expected, rtol=1e-12, atol=1e-12)
    values, active = data[1], data[2]
    np.testing.assert_allclose(ret, np.where(active, expected + values, 0.0), atol=1e-12)
    assert data[3].any() and data[4].any(), "the scenario has terminations and truncations"


def test_termination_is_not_bootstrapped_but_truncation_is():
    # one UAV, two one-step episodes: reward 1, value 0, final value 5 after the truncation
    shape = (2, 1, 1)
    rewards, values = np.ones(shape), np.zeros(shape)
    active = np.ones(shape, bool)
    term = np.array([True, False]).reshape(shape)
    trunc = np.array([False, True]).reshape(shape)
    final_values = np.array([0.0, 5.0]).reshape(shape)
    adv, _ = compute_gae(rewards, values, active, term, trunc, final_values,
                         np.full((1, 1), 100.0), GAMMA, LAM)
    assert adv[0, 0, 0] == pytest.approx(1.0)            # ends: nothing after it counts
    assert adv[1, 0, 0] == pytest.approx(1.0 + GAMMA * 5.0)


def test_inactive_steps_carry_nothing():
    data = list(synthetic_rollout(np.random.default_rng(7)))
    adv, ret = compute_gae(*data, GAMMA, LAM)
    assert np.all(adv[~data[2]] == 0.0) and np.all(ret[~data[2]] == 0.0)


def test_real_rollout_matches_the_loop_and_keeps_trajectories_contiguous(tmp_path):
    from mjcorridor.config import EnvConfig, Limits
    from mjcorridor.training.transrl import Args, Trainer

    short = EnvConfig(limits=Limits(t_max=12))  # some UAVs are still flying at T_max
    trainer = Trainer(Args(corridors=1, num_worlds=6, num_uavs=4, rollout_steps=60,
                           out=str(tmp_path), progress=False, tensorboard=False), short)
    buf = trainer.collect()
    ended = buf.terminated | buf.truncated
    assert buf.terminated.any() and buf.truncated.any() and (~buf.active).any()
    assert np.all(buf.final_values[buf.truncated] != 0.0)  # V(final observation) was taken
    # a UAV that flew and did not end flies the next step too: trajectories have no holes
    assert np.all(buf.active[1:] | ~(buf.active[:-1] & ~ended[:-1]))
    data = (buf.rewards, buf.values, buf.active, buf.terminated, buf.truncated,
            buf.final_values, buf.next_values)
    adv, _ = compute_gae(*data, GAMMA, LAM)
    np.testing.assert_allclose(adv, reference_gae(*data), rtol=1e-5, atol=1e-6)


def test_worlds_of_different_n_keep_each_uavs_own_trajectory_for_gae(tmp_path):
    """--uav-mix: worlds of 2, 3 and 5 UAVs in one rollout (padded to 5 slots). The
    transitions' advantages are GAE over each real UAV's own trajectories, computed world by
    world on its own UAVs only; padding slots never fly and give no transitions."""
    from mjcorridor.config import EnvConfig, Limits
    from mjcorridor.training.actor import transitions
    from mjcorridor.training.transrl import Args, Trainer

    short = EnvConfig(limits=Limits(t_max=12))  # some UAVs are still flying at T_max
    trainer = Trainer(Args(corridors=1, num_worlds=6, uav_mix="2,3,5", rollout_steps=60,
                           out=str(tmp_path), progress=False, tensorboard=False), short)
    counts = [2, 2, 3, 3, 5, 5]
    assert trainer.collector.uavs.tolist() == counts
    buf = trainer.collect()
    assert buf.active.shape == (60, 6, 5)
    for w, n in enumerate(counts):
        assert not buf.active[:, w, n:].any() and not buf.rewards[:, w, n:].any()
        assert buf.active[:, w, :n].sum(0).min() > 12   # every real UAV flew more than one episode
    assert buf.terminated.any() and buf.truncated.any()
    data = transitions(buf, GAMMA, LAM)
    expected = np.zeros_like(buf.rewards)
    for w, n in enumerate(counts):
        own = (slice(None), slice(w, w + 1), slice(0, n))
        expected[own] = reference_gae(buf.rewards[own], buf.values[own], buf.active[own],
                                      buf.terminated[own], buf.truncated[own],
                                      buf.final_values[own], buf.next_values[w:w + 1, :n])
    rows = np.flatnonzero(buf.active.reshape(-1))
    assert len(data) == len(rows) == sum(buf.active[:, w, :n].sum() for w, n in enumerate(counts))
    np.testing.assert_allclose(data.adv, expected.reshape(-1)[rows], rtol=1e-5, atol=1e-6)
    # finished episodes are reported over their own UAVs: arrival is a multiple of 1/n
    for episode in buf.episodes:
        n = int(episode["status"].sum())
        arrived = episode["arrival"] * n
        assert n in (2, 3, 5) and arrived == pytest.approx(round(arrived))
