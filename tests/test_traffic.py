"""Traffic (docs/design.md section 14): departure schedules, WAITING slots, continuous flow,
flight records, per-flight GAE and the flow metrics of evaluate."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import mjcorridor as mjc
from mjcorridor.batch import ARRIVED, FLYING, TIMEOUT, WAITING
from mjcorridor.config import Limits, SpawnConfig
from mjcorridor.evaluate import FlowResult, flow_metrics
from mjcorridor.traffic import FlightRecords, Traffic
from mjcorridor.training.ppo import compute_gae
from tests.data.machine import machine, within_rounding
from tests.data.make_together_fixture import CASES, run

DATA = Path(__file__).parent / "data" / "together_episodes.npz"
GAMMA, LAM = 0.99, 0.95


def traffic_config(**fields) -> mjc.EnvConfig:
    return replace(mjc.EnvConfig(), traffic=mjc.TrafficConfig(**fields))


def live(batch) -> bool:
    return bool(((batch.status == FLYING) | (batch.status == WAITING)).any())


class Hover:
    """A policy of zero acceleration (rho = 0) for every UAV."""

    def act(self, obs, deterministic=True):
        return np.zeros((*obs["mask"].shape[:-1], 3))


def hover(batch) -> np.ndarray:
    return np.zeros((batch.num_worlds, batch.num_uavs, 3))


def fly_episode(batch, policy, seed=0, steps=None):
    """Step `batch` with `policy` until no slot flies or waits (or `steps` steps); returns
    the flight records and the per-step (status, departure_steps) history."""
    obs, _ = batch.reset(seed)
    flights, history = [], [(batch.status.copy(), batch.departure_steps.copy())]
    t = 0
    while live(batch) and (steps is None or t < steps):
        obs, *_, info = batch.step(policy.act(obs))
        flights.append(info["flights"])
        history.append((batch.status.copy(), batch.departure_steps.copy()))
        t += 1
    return FlightRecords.concatenate(flights), history


# ---------------------------------------------------------------------- together
@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("traffic", ["default", "explicit"])
def test_together_reproduces_the_trajectories_of_before_traffic(case, traffic):
    """The paper's episodes (together, not continuous) are those recorded before
    TrafficConfig existed (tests/data/make_together_fixture.py): bit for bit on the machine
    that recorded them; elsewhere every status, termination and mask equal and every float
    within 1e-9 of its array's scale (float64 rounding differs across CPUs and libm builds
    by about 1e-16 per operation; a_max changed by one part in a million fails it)."""
    config = (mjc.EnvConfig() if traffic == "default"
              else traffic_config(schedule="together", continuous=False, size=3, rate=0.7))
    got = run(CASES[case], config)
    want = np.load(DATA)
    assert sorted(f"{case}/{key}" for key in got) == sorted(
        k for k in want.files if k.startswith(f"{case}/"))
    same_machine = str(want["machine"]) == machine()
    for key, value in got.items():
        if same_machine:
            np.testing.assert_array_equal(value, want[f"{case}/{key}"], err_msg=key, strict=True)
        else:
            within_rounding(f"{case}/{key}", value, want[f"{case}/{key}"], 1e-9)


def test_together_has_no_waiting_and_no_flight_records():
    batch = mjc.CorridorBatch(2, 4, "cttc", seed=0)
    batch.reset()
    _, *_, info = batch.step(np.full((2, 4, 3), 0.5))
    assert "flights" not in info and not (batch.status == WAITING).any()
    assert not batch.due_steps.any() and not batch.departure_steps.any()


# ---------------------------------------------------------------------- schedules
def test_waves_depart_on_schedule_when_the_disc_is_free():
    config = traffic_config(schedule="waves", size=2, interval=6)
    batch = mjc.CorridorBatch(3, 7, "cttc", seed=1, config=config, test=True)
    flights, history = fly_episode(batch, mjc.ScriptedPolicy(config))
    want = (np.arange(7) // 2) * 6
    for w in range(3):
        np.testing.assert_array_equal(np.sort(flights.scheduled[flights.world == w]), want)
    assert np.all(flights.departure == flights.scheduled) and not flights.delay.any()
    # before its wave a slot waits, from it on it flies
    for t, (status, _) in enumerate(history[:20]):
        np.testing.assert_array_equal(status[:, want <= t] != WAITING, True)
        np.testing.assert_array_equal(status[:, want > t], WAITING)
    assert flights.count == 21


def test_poisson_due_steps_are_a_poisson_process_of_the_rate():
    """Counts of flights due per step over many steps: mean and variance rate (within 5
    standard errors), P(no departure) = exp(-rate)."""
    rate, steps, worlds = 0.7, 4000, 8
    traffic = Traffic(mjc.TrafficConfig(schedule="poisson", rate=rate), worlds, 1, Limits(),
                      SpawnConfig(), 2.0)
    rng = np.random.default_rng(0)
    traffic.reset(np.arange(worlds), rng)
    due = [traffic.due[:, 0].copy()]
    while min(d.min() for d in due[-1:]) < steps:       # queue flights one per world
        traffic.queue(np.arange(worlds), np.zeros(worlds, dtype=np.int64), 0, rng)
        due.append(traffic.due[:, 0].copy())
    due = np.stack(due, axis=1)                                             # (W, flights)
    counts = np.stack([np.bincount(d[d < steps], minlength=steps) for d in due])
    se = np.sqrt(rate / counts.size)
    assert abs(counts.mean() - rate) < 5 * se
    assert abs(counts.var() - rate) < 5 * np.sqrt(2 * rate ** 2 / counts.size + rate / counts.size)
    assert abs(np.mean(counts == 0) - np.exp(-rate)) < 5 * np.sqrt(
        np.exp(-rate) * (1 - np.exp(-rate)) / counts.size)
    assert np.all(np.diff(due, axis=1) >= 0)                    # flights queue in time order


def test_poisson_departures_follow_the_schedule_when_the_disc_is_free():
    config = traffic_config(schedule="poisson", rate=0.15, continuous=True, horizon=400)
    batch = mjc.CorridorBatch(4, 24, "cttc", seed=2, config=config, test=True)
    flights, _ = fly_episode(batch, mjc.ScriptedPolicy(config))
    departed = flights.departed
    assert np.all(flights.departure[departed] == flights.scheduled[departed])
    expected = 0.15 * 400 * 4
    assert abs(departed.sum() - expected) < 5 * np.sqrt(expected)
    assert not flights.slot_wait.any()


def blocked_batch(mode="kinematic", interval=3):
    """Two slots, waves of one every `interval` steps: uav_0 departs at 0 and is put, at
    rest, on the spawn point of uav_1's flight (due at `interval`)."""
    config = traffic_config(schedule="waves", size=1, interval=interval)
    batch = mjc.CorridorBatch(1, 2, "cttc", seed=3, config=config, test=True, mode=mode)
    batch.reset()
    assert batch.status[0].tolist() == [FLYING, WAITING]
    spot = batch.positions[0, 1].copy()
    batch.set_state(positions=np.stack([spot, spot])[None], velocities=np.zeros((1, 2, 3)))
    return batch, spot


def test_a_due_uav_waits_while_its_spawn_point_is_occupied_and_its_delay_is_recorded():
    batch, spot = blocked_batch()
    for _ in range(10):
        _, rewards, term, trunc, info = batch.step(hover(batch))
        assert batch.status[0].tolist() == [FLYING, WAITING]       # no collision either
        assert not info["flights"].count and not term.any() and not trunc.any()
    assert batch.due_steps[0, 1] == 3 and batch.departure_steps[0, 1] == -1
    normal = batch.packed_routes.entry_frame[0, 2]
    batch.set_state(positions=np.stack([spot + 2.0 * normal, spot])[None])
    batch.step(hover(batch))
    assert batch.status[0, 1] == FLYING and batch.departure_steps[0, 1] == 11
    np.testing.assert_array_equal(batch.positions[0, 1], spot)
    records = []
    while live(batch):
        *_, info = batch.step(np.tile([[0.3, 0.0, 0.5]], (1, 2, 1)))
        records.append(info["flights"])
    flights = FlightRecords.concatenate(records)
    late = flights.slot == 1
    assert flights.departure[late].tolist() == [11] and flights.scheduled[late].tolist() == [3]
    assert flights.delay[late].tolist() == [8] and flights.slot_wait[late].tolist() == [0]


@pytest.mark.parametrize("offset, departs", [(-1e-6, False), (1e-6, True)])
def test_the_spawn_point_is_clear_beyond_d_safe_plus_a_first_step(offset, departs):
    batch, spot = blocked_batch(interval=2)
    limits = batch.config.limits
    clearance = limits.d_safe + 0.5 * limits.a_max * limits.dt ** 2
    normal = batch.packed_routes.entry_frame[0, 2]
    batch.set_state(positions=np.stack([spot + (clearance + offset) * normal, spot])[None])
    batch.step(hover(batch))
    batch.step(hover(batch))
    assert (batch.status[0, 1] == FLYING) == departs


def test_departures_equal_a_loop_over_worlds_and_slots():
    """Traffic.departing against a plain loop: due, no flying UAV within the clearance, no
    lower-numbered due flight within it either."""
    rng = np.random.default_rng(4)
    b, n = 30, 9
    traffic = Traffic(mjc.TrafficConfig(schedule="waves", size=3, interval=2), b, n, Limits(),
                      SpawnConfig(), 2.0)
    traffic.reset(np.arange(b), rng)
    status = rng.choice([FLYING, WAITING, ARRIVED], size=(b, n)).astype(np.int8)
    positions = rng.normal(scale=0.5, size=(b, n, 3))
    steps = rng.integers(0, 8, size=b)
    w, i = traffic.departing(status, positions, steps)
    got = set(zip(w.tolist(), i.tolist(), strict=True))
    want = set()
    for world in range(b):
        due = [j for j in range(n) if status[world, j] == WAITING
               and traffic.due[world, j] <= steps[world]]
        for j in due:
            near = [k for k in range(n) if k != j and np.linalg.norm(
                positions[world, k] - positions[world, j]) < traffic.clearance]
            if not any(status[world, k] == FLYING or (
                    k in due and traffic.flight[world, k] < traffic.flight[world, j])
                    for k in near):
                want.add((world, j))
    assert got == want and 0 < len(want) < b * n


@pytest.mark.parametrize("schedule", ["waves", "poisson", "together"])
def test_queueing_equals_a_loop_over_worlds_and_slots(schedule):
    """Traffic.queue against a plain loop: the freed slots of each world take its next
    flight numbers in slot order; waves and poisson due steps follow from the number (the
    poisson gaps are the same draws, one per flight, in (world, slot) order)."""
    cfg = mjc.TrafficConfig(schedule=schedule, size=2, interval=3, rate=0.6)
    b, n = 5, 6
    traffic = Traffic(cfg, b, n, Limits(), SpawnConfig(), 2.0)
    rng = np.random.default_rng(9)
    traffic.reset(np.arange(b), rng)
    issued, clock = traffic.issued.copy(), traffic.clock.copy()
    for now in (4, 9, 15):
        w, i = np.nonzero(rng.random((b, n)) < 0.4)
        gaps = np.random.default_rng(now).exponential(1.0 / cfg.rate, len(w))
        traffic.queue(w, i, now, np.random.default_rng(now))
        for j, (world, slot) in enumerate(zip(w, i, strict=True)):
            k = issued[world]
            issued[world] += 1
            if schedule == "poisson":
                clock[world] += gaps[j]
                due = int(np.floor(clock[world]))
            else:
                due = (k // 2) * 3 if schedule == "waves" else now
            assert traffic.flight[world, slot] == k and traffic.due[world, slot] == due
            assert traffic.queued[world, slot] == now and traffic.departure[world, slot] == -1
            assert traffic.point[world, slot] == traffic.order[world, k % 19]
        np.testing.assert_array_equal(traffic.issued, issued)


# ---------------------------------------------------------------------- waiting slots
def test_a_waiting_uav_is_not_observed_collides_with_nobody_gets_no_reward():
    batch, spot = blocked_batch()
    obs = batch.observation()
    assert not obs["self"][0, 1].any() and not obs["mask"][0, 1].any()
    assert not obs["mask"][0, 0].any()        # uav_0 sits on it and sees nobody
    for _ in range(2):
        obs, rewards, term, trunc, info = batch.step(hover(batch))
        assert rewards[0, 1] == 0.0 and all(v[0, 1] == 0.0 for v in info["reward_terms"].values())
        assert info["reward_terms"]["liability"][0, 0] == 0.0
        assert not info["active"][0, 1] and not obs["self"][0, 1].any()


def test_a_waiting_uavs_action_is_ignored():
    def run(action):
        config = traffic_config(schedule="waves", size=1, interval=4)
        batch = mjc.CorridorBatch(2, 3, "cttc", seed=5, config=config, test=True)
        obs, _ = batch.reset()
        out = []
        for _ in range(12):
            actions = mjc.ScriptedPolicy(config).act(obs)
            actions[batch.status == WAITING] = action
            obs, rewards, *_ = batch.step(actions)
            out.append((batch.positions.copy(), rewards, obs["self"]))
        return out
    for a, b in zip(run(np.nan), run(0.5), strict=True):
        for x, y in zip(a, b, strict=True):
            np.testing.assert_array_equal(x, y)


def test_waiting_uavs_are_parked_out_of_reach_in_physics_mode():
    from mjcorridor.physics import parking_spots
    batch, spot = blocked_batch("physics")
    for _ in range(3):
        batch.step(hover(batch))
    qpos = batch._backend.qpos[0]
    np.testing.assert_allclose(qpos[7:10], parking_spots(2)[1])          # uav_1 waits there
    np.testing.assert_allclose(qpos[0:3], spot, atol=1e-9)               # uav_0 hovers on it
    assert batch.status[0].tolist() == [FLYING, WAITING]


@pytest.mark.parametrize("schedule", ["waves", "poisson"])
def test_parallel_api_test_with_warnings_as_errors(schedule):
    import warnings

    from pettingzoo.test import parallel_api_test
    config = traffic_config(schedule=schedule, size=2, interval=5, rate=0.3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(mjc.parallel_env(num_uavs=5, seed=0, config=config), num_cycles=300)


def test_env_keeps_waiting_agents_until_their_flight_ends():
    config = traffic_config(schedule="waves", size=1, interval=8)
    env = mjc.parallel_env(num_uavs=3, seed=0, config=config, test=True)
    obs, infos = env.reset()
    assert [infos[a]["status"] for a in env.agents] == ["flying", "waiting", "waiting"]
    assert not obs["uav_2"]["self"].any()
    policy = mjc.ScriptedPolicy(config)
    seen_waiting, t = set(), 0
    while env.agents:
        actions = {a: policy.act({k: v[None] for k, v in obs[a].items()})[0] for a in env.agents}
        obs, rewards, term, trunc, infos = env.step(actions)
        t += 1
        for a, info in infos.items():
            if info["status"] == "waiting":
                seen_waiting.add(a)
                assert rewards[a] == 0.0 and not (term[a] or trunc[a])
    assert seen_waiting == {"uav_1", "uav_2"} and t > 16


def test_env_waiting_agents_are_truncated_at_t_max():
    config = replace(traffic_config(schedule="waves", size=1, interval=50),
                     limits=Limits(t_max=20))
    env = mjc.parallel_env(num_uavs=2, seed=0, config=config, test=True)
    env.reset()
    for _ in range(20):
        _, _, term, trunc, infos = env.step({a: np.zeros(3) for a in env.agents})
    assert trunc == {"uav_0": True, "uav_1": True} and not any(term.values())
    assert infos["uav_1"]["status"] == "timeout" and env.agents == []


# ---------------------------------------------------------------------- continuous flow
def continuous_batch(mode="kinematic", obstacles=0, **fields):
    fields = {"schedule": "poisson", "rate": 0.4, "continuous": True, "horizon": 150, **fields}
    config = traffic_config(**fields)
    if obstacles:
        config = replace(config, obstacles=mjc.ObstacleConfig(static=obstacles, mobile=1))
    return mjc.CorridorBatch(3, 12, "cttc", seed=6, config=config, test=True, mode=mode)


@pytest.mark.parametrize("mode, obstacles", [("kinematic", 0), ("kinematic", 2),
                                             ("physics", 2)])
def test_continuous_flow_recycles_slots_and_records_every_flight_once(mode, obstacles):
    batch = continuous_batch(mode, obstacles)
    policy = mjc.ScriptedPolicy(batch.config)
    flights, history = fly_episode(batch, policy)
    assert len(history) == 151 and batch.steps.tolist() == [150] * 3   # the horizon, no more
    assert batch.status.shape == (3, 12)
    assert np.all(flights.end <= 150) and np.all(flights.scheduled < 150)
    for w in range(3):
        numbers = np.sort(flights.flight[flights.world == w])
        np.testing.assert_array_equal(numbers, np.arange(len(numbers)))  # one record each
    per_slot = np.bincount(flights.world * 12 + flights.slot, minlength=36)
    assert per_slot.max() >= 3                                         # slots were reused
    # the records tell the same story as the per-step statuses
    departures = sum(int(np.sum((s == FLYING) & (d == t)))
                     for t, (s, d) in enumerate(history))
    assert departures == flights.departed.sum()
    censored = flights.censored
    assert np.all(flights.end[censored] == 150)
    assert set(flights.outcome[censored].tolist()) <= {TIMEOUT, WAITING}
    assert np.all(flights.outcome[~flights.departed] == WAITING)


def test_a_flight_is_cut_by_its_own_flight_limit_in_continuous_flow():
    config = replace(traffic_config(schedule="together", continuous=True, horizon=60),
                     limits=Limits(t_max=15))
    batch = mjc.CorridorBatch(1, 2, "cttc", seed=0, config=config, test=True)
    flights, _ = fly_episode(batch, Hover())
    limited = (flights.outcome == TIMEOUT) & ~flights.censored
    assert limited.sum() >= 4 and np.all(flights.travel[limited] == 15)


def test_continuous_state_dict_continues_exactly():
    batch = continuous_batch()
    policy = mjc.ScriptedPolicy(batch.config)
    obs, _ = batch.reset()
    for _ in range(40):
        obs, *_ = batch.step(policy.act(obs))
    saved = batch.state_dict()
    twin = continuous_batch()
    twin.reset()
    twin.load_state_dict(saved)
    for _ in range(30):
        actions = policy.act(obs)
        obs, r1, *_, i1 = batch.step(actions)
        _, r2, *_, i2 = twin.step(actions)
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(batch.positions, twin.positions)
        for a, b in zip(i1["flights"], i2["flights"], strict=True):
            np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="differ in having traffic"):
        mjc.CorridorBatch(3, 12, "cttc", seed=6, test=True).load_state_dict(saved)


def test_per_flight_gae_equals_a_reference_computed_flight_by_flight():
    """A rollout of continuous flow (slots recycled at once, worlds reset at the horizon):
    compute_gae over (T, W, N) slots equals GAE run flight by flight, each flight's steps
    found from its record (departure to end in its world's episode)."""
    rng = np.random.default_rng(8)
    config = traffic_config(schedule="together", continuous=True, horizon=25)
    batch = mjc.CorridorBatch(3, 4, "cttc", seed=8, config=config, test=True, auto_reset=True)
    obs, _ = batch.reset()
    t_len, shape = 70, (70, 3, 4)
    rewards, values = rng.normal(size=shape), rng.normal(size=shape)   # inactive: must not leak
    active, term, trunc = (np.zeros(shape, bool) for _ in range(3))
    final_values = np.zeros(shape)
    episode, before = np.zeros((t_len, 3), int), np.zeros((t_len, 3), int)
    flights, count = [], np.zeros(3, int)
    actions = rng.random((t_len, 3, 4, 3)) * [0.6, 0.2, 1.0]
    for t in range(t_len):
        episode[t], before[t] = count, batch.steps
        obs, _, term[t], trunc[t], info = batch.step(actions[t])
        active[t] = info["active"]
        final_values[t][trunc[t]] = rng.normal(size=trunc[t].sum())
        f = info["flights"]
        flights += [(w, s, count[w], d, e, o) for w, s, d, e, o in zip(
            f.world, f.slot, f.departure, f.end, f.outcome, strict=True) if d >= 0]
        count += info["done_worlds"]
    flying = np.argwhere(batch.status == FLYING)
    flights += [(w, s, count[w], batch.departure_steps[w, s], 10 ** 9, FLYING)
                for w, s in flying]
    next_values = rng.normal(size=(3, 4))
    adv, ret = compute_gae(rewards, values, active, term, trunc, final_values, next_values,
                           GAMMA, LAM)
    expected, covered = np.zeros(shape), np.zeros(shape, bool)
    for w, s, ep, d, e, outcome in flights:
        steps = [t for t in range(t_len) if episode[t, w] == ep and d <= before[t, w] < e]
        bootstrap = (next_values[w, s] if outcome == FLYING
                     else final_values[steps[-1], w, s] if outcome == TIMEOUT else 0.0)
        gae = 0.0
        for j in reversed(range(len(steps))):
            t = steps[j]
            following = bootstrap if j == len(steps) - 1 else values[steps[j + 1], w, s]
            gae = rewards[t, w, s] + GAMMA * following - values[t, w, s] + GAMMA * LAM * gae
            expected[t, w, s] = gae
            covered[t, w, s] = True
    np.testing.assert_array_equal(covered, active)           # every active step: one flight
    np.testing.assert_allclose(adv, expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(ret, np.where(active, expected + values, 0.0), atol=1e-12)
    per_slot = np.bincount([w * 4 + s for w, s, *_ in flights])
    adjacent = any(term[t, w, s] and active[t + 1, w, s]
                   for t in range(t_len - 1) for w in range(3) for s in range(4))
    assert per_slot.max() >= 3 and adjacent and trunc.any()


# ---------------------------------------------------------------------- flow metrics
def test_flow_metrics_of_known_records():
    """Two worlds, horizon 100, measured window [10, 80): hand-counted figures."""
    rows = [  # world, slot, flight, scheduled, queued, departure, end, outcome, censored
        (0, 0, 0, 0, 0, 0, 40, ARRIVED, False),          # before the warm-up: not measured
        (0, 1, 1, 10, 0, 12, 50, ARRIVED, False),        # delay 2
        (0, 0, 2, 20, 40, 44, 60, mjc.COLLIDED, False),  # delay 24, 20 of them for a slot
        (1, 0, 0, 30, 0, 30, 70, ARRIVED, False),
        (1, 1, 1, 50, 0, 56, 100, TIMEOUT, True),        # still flying at the horizon
        (1, 0, 2, 79, 70, -1, 100, WAITING, True),       # never departed
        (1, 1, 3, 85, 0, 90, 100, TIMEOUT, True),        # after the window: not measured
    ]
    flights = FlightRecords(*(np.array(c) for c in zip(*rows, strict=True)))
    m = flow_metrics(flights, worlds=2, horizon=100, warmup=10, cooldown=20)
    assert (m["flights"], m["measured"], m["departed"], m["in_flight"], m["queued"]) == (
        7, 5, 4, 1, 1)
    assert m["arrival_rate"] == 2 / 5 and m["collision_rate"] == 1 / 5
    assert m["unfinished_rate"] == 2 / 5 and m["timeout_rate"] == 0.0
    assert m["loss_rate"] == pytest.approx(3 / 5)
    assert m["achieved_inflow"] == pytest.approx(4 / (2 * 70))     # departures at 12..56
    assert m["throughput"] == pytest.approx(100 * 3 / (2 * 90))    # arrivals at 40, 50, 70
    assert m["mean_delay"] == pytest.approx((2 + 24 + 0 + 6) / 4)
    assert m["slot_bound"] == pytest.approx(1 / 5)
    assert m["mean_travel_time"] == pytest.approx((38 + 40) / 2)


def test_evaluate_gives_flow_results_for_continuous_traffic():
    config = traffic_config(schedule="poisson", rate=0.2, continuous=True, horizon=200)
    result = mjc.evaluate(mjc.ScriptedPolicy(config), route="cttc", num_uavs=20, episodes=5,
                          config=config, num_worlds=3, warmup=20, cooldown=80)
    assert isinstance(result, FlowResult)
    rates = ("arrival_rate", "collision_rate", "breach_rate", "obstacle_rate", "timeout_rate",
             "unfinished_rate")
    assert sum(getattr(result, r) for r in rates) == pytest.approx(1.0)
    assert result.worlds == 5 and result.measured > 60
    assert abs(result.achieved_inflow - 0.2) < 0.06 and result.arrival_rate > 0.95
    assert 40 < result.mean_travel_time < 70 and result.throughput > 10


# ---------------------------------------------------------------------- bad input
@pytest.mark.parametrize("fields, message", [
    ({"rate": -0.1}, r"^TrafficConfig.rate must be a positive number"),
    ({"rate": 0.0}, r"^TrafficConfig.rate must be a positive number"),
    ({"rate": float("nan")}, r"^TrafficConfig.rate must be a positive number"),
    ({"interval": 0}, r"^TrafficConfig.interval must be an integer >= 1, got 0$"),
    ({"size": 0}, r"^TrafficConfig.size must be an integer >= 1"),
    ({"horizon": 0}, r"^TrafficConfig.horizon must be an integer >= 1, got 0$"),
    ({"horizon": 2.5}, r"^TrafficConfig.horizon must be an integer >= 1"),
    ({"schedule": "burst"}, r"^TrafficConfig.schedule must be one of together, waves, poisson"),
    ({"continuous": 1}, r"^TrafficConfig.continuous must be True or False"),
])
def test_bad_traffic_config_is_one_line_value_error(fields, message):
    with pytest.raises(ValueError, match=message) as err:
        mjc.TrafficConfig(**fields)
    assert "\n" not in str(err.value)


def test_env_refuses_continuous_flow_and_set_state_refuses_waiting_changes():
    with pytest.raises(ValueError, match="flies each agent once"):
        mjc.parallel_env(config=traffic_config(continuous=True))
    batch, _ = blocked_batch()
    with pytest.raises(ValueError, match="WAITING is the traffic schedule's: uav_1"):
        batch.set_state(status=np.array([[FLYING, FLYING]]))
    with pytest.raises(ValueError, match="WAITING is the traffic schedule's: uav_0"):
        batch.set_state(status=np.array([[WAITING, WAITING]]))
    with pytest.raises(ValueError, match="warmup .* and cooldown"):
        config = traffic_config(continuous=True, horizon=50)
        mjc.evaluate(mjc.ScriptedPolicy(), num_uavs=2, episodes=1, config=config,
                     warmup=30, cooldown=20)
