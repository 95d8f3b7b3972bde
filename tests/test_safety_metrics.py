"""mjcorridor.evaluation.safety_metrics: the metrics against a plain loop over the recorded
info arrays and states of real runs, and its small helpers against hand-worked cases."""

import dataclasses
import math

import numpy as np
import pytest

import mjcorridor as mjc
from mjcorridor.batch import CorridorBatch
from mjcorridor.evaluation.safety_metrics import (
    SEPARATIONS,
    SafetyMetrics,
    first_violation_summary,
    kaplan_meier_median,
    plot_cdf,
)
from mjcorridor.names import ARRIVED, BREACHED, COLLIDED, FLYING, OBSTACLE

VIOLATED = (COLLIDED, BREACHED, OBSTACLE)


def _config(mode: str, obstacles: bool = True) -> mjc.EnvConfig:
    base = mjc.scenario("htransrl-l20").config if obstacles else mjc.EnvConfig()
    return dataclasses.replace(base, safety=mjc.SafetyConfig(mode=mode))


def _run(config: mjc.EnvConfig, worlds: int = 3, uavs: int = 10, seed: int = 4):
    """Fly a noisy scripted policy on cttc; returns the batch, the metrics and, per step,
    (the info, the positions, obstacle positions and current corridors after it)."""
    batch = CorridorBatch(worlds, uavs, "cttc", config=config)
    policy = mjc.ScriptedPolicy(config)
    rng = np.random.default_rng(seed)
    obs, _ = batch.reset(seed)
    metrics = SafetyMetrics(batch)
    steps = []
    while (batch.status == FLYING).any():
        act = np.clip(policy.act(obs, deterministic=True)
                      + rng.normal(0.0, 0.3, (worlds, uavs, 3)), 0.0, 1.0)
        obs, *_, info = batch.step(act)
        metrics.update(batch, info)
        steps.append((info, batch.positions.copy(), batch.obstacle_positions.copy(),
                      batch.current_corridor.copy()))
    return batch, metrics, steps


def _reference(batch, steps):
    """The counts, per-world minima and first violations by plain loops."""
    cfg = batch.config
    B, N = batch.num_worlds, batch.num_uavs
    routes = batch.routes
    counts = dict(uav_steps=0, changed=0, infeasible=0, correction=0.0)
    world_min = {name: [math.inf] * B for name in SEPARATIONS}
    first = [-1] * B
    clock = [0] * B
    for info, p, o, corridor in steps:
        for w in range(B):
            if not info["active"][w].any():
                continue
            clock[w] += 1
            bad = False
            for i in range(N):
                if not info["active"][w, i]:
                    continue
                counts["uav_steps"] += 1
                if "safety" in info:
                    counts["changed"] += bool(info["safety"]["changed"][w, i])
                    counts["infeasible"] += bool(info["safety"]["infeasible"][w, i])
                    counts["correction"] += float(info["safety"]["correction"][w, i])
                bad |= int(info["status"][w, i]) in VIOLATED
                for j in range(N):
                    if j != i and info["active"][w, j]:
                        d = math.dist(p[w, i], p[w, j])
                        if d < cfg.observation.sensing_radius:
                            world_min["pair"][w] = min(world_min["pair"][w], d)
                            bad |= d < cfg.limits.d_safe
                for m in range(o.shape[1]):
                    d = math.dist(p[w, i], o[w, m]) - cfg.obstacles.radius
                    world_min["obstacle"][w] = min(world_min["obstacle"][w], d)
                    bad |= d < cfg.limits.d_safe
                tube = routes[w].corridors[int(corridor[w, i])]
                d = -float(tube.wall_distance(p[w, i]))
                world_min["wall"][w] = min(world_min["wall"][w], d)
                bad |= d < 0.0
            if bad and first[w] < 0:
                first[w] = clock[w]
    return counts, world_min, first, clock


@pytest.mark.parametrize("mode", ["none", "cbf"])
def test_metrics_match_a_plain_loop_over_the_recorded_steps(mode):
    batch, metrics, steps = _run(_config(mode), worlds=2, uavs=8)
    counts, world_min, first, clock = _reference(batch, steps)
    r = metrics.result()
    assert r["uav_steps"] == counts["uav_steps"] > 0
    assert r["intervention_rate"] == pytest.approx(counts["changed"] / counts["uav_steps"])
    assert r["mean_correction"] == pytest.approx(counts["correction"] / counts["uav_steps"])
    assert r["infeasible_steps"] == counts["infeasible"]
    if mode == "cbf":
        assert counts["changed"] > 0           # the noisy policy needs the filter sometimes
    else:
        assert r["intervention_rate"] == 0.0 and r["mean_correction"] == 0.0
    for name in SEPARATIONS:
        np.testing.assert_allclose(r[f"world_min_{name}"], world_min[name], rtol=0,
                                   atol=1e-9)
    assert r["first_violation"].tolist() == first
    assert metrics.steps.tolist() == clock


def test_an_ended_flight_is_a_violation_even_when_its_end_sample_is_clear():
    """Every world with a collided, breached or obstacle-hit UAV has a first violation no
    later than that UAV's last step; a world where all arrived and stayed clear has none."""
    batch, metrics, steps = _run(_config("none"), worlds=6, uavs=14, seed=1)
    status = batch.status
    assert np.isin(status, VIOLATED).any()
    first = metrics.result()["first_violation"]
    for w in range(batch.num_worlds):
        ended = [k + 1 for k, (info, *_) in enumerate(steps)
                 if np.isin(info["status"][w][info["active"][w]], VIOLATED).any()]
        if ended:
            assert 0 < first[w] <= ended[0]
    clean = (status == ARRIVED).all(axis=1) & (metrics.world_min["pair"] >= 0.4) & (
        metrics.world_min["wall"] >= 0.0) & (metrics.world_min["obstacle"] >= 0.4)
    assert (first[clean] == -1).all()


def test_first_violation_summary_censors_clean_episodes():
    _, metrics, _ = _run(_config("none"), worlds=6, uavs=14, seed=1)
    summary = first_violation_summary(metrics)
    seen = metrics.first_violation >= 0
    assert summary["violation_episodes"] == int(seen.sum()) > 0
    assert summary["first_violation_observed"] == np.median(metrics.first_violation[seen])
    times = np.where(seen, metrics.first_violation, metrics.steps)
    assert (summary["first_violation_median"] == kaplan_meier_median(times, seen)
            or math.isnan(summary["first_violation_median"]))


def test_kaplan_meier_median_by_hand():
    # S(2) = 3/4; at 5 two are at risk and one fails: S = 3/8 <= 1/2
    t = np.array([2.0, 3.0, 5.0, 8.0])
    assert kaplan_meier_median(t, np.array([True, False, True, True])) == 5.0
    assert math.isnan(kaplan_meier_median(t, np.zeros(4, bool)))
    assert kaplan_meier_median(t, np.ones(4, bool)) == 3.0   # S(3) = 1/2
    assert math.isnan(kaplan_meier_median(t, np.array([True, False, False, False])))


def test_concatenate_joins_chunks_as_one_run():
    _, a, _ = _run(_config("cbf", obstacles=False), worlds=1, uavs=6, seed=3)
    _, b, _ = _run(_config("cbf", obstacles=False), worlds=2, uavs=6, seed=5)
    both = SafetyMetrics.concatenate([a, b])
    r, ra, rb = both.result(), a.result(), b.result()
    assert r["uav_steps"] == ra["uav_steps"] + rb["uav_steps"]
    assert r["infeasible_steps"] == ra["infeasible_steps"] + rb["infeasible_steps"]
    assert r["intervention_rate"] == pytest.approx(
        (a.changed + b.changed) / (a.uav_steps + b.uav_steps))
    for name in SEPARATIONS:
        assert r[f"world_min_{name}"].tolist() == [*ra[f"world_min_{name}"],
                                                   *rb[f"world_min_{name}"]]
    with pytest.raises(ValueError, match="at least one"):
        SafetyMetrics.concatenate([])


def test_plot_cdf_writes_a_png(tmp_path):
    _, metrics, _ = _run(_config("none"), worlds=2)
    path = tmp_path / "cdf.png"
    plot_cdf({"cbf": metrics.result()}, path, d_safe=0.4)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_continuous_flow_violations_come_from_the_flight_records():
    config = dataclasses.replace(
        _config("cbf", obstacles=False),
        traffic=mjc.TrafficConfig(schedule="poisson", rate=0.3, continuous=True,
                                  horizon=120))
    batch = CorridorBatch(2, 6, "cttc", config=config)
    policy = mjc.ScriptedPolicy(config)
    obs, _ = batch.reset(2)
    metrics = SafetyMetrics(batch)
    active, records = 0, []
    while not np.all(batch.steps >= 120):
        obs, *_, info = batch.step(policy.act(obs, deterministic=True))
        metrics.update(batch, info)
        active += int(info["active"].sum())
        records.append(info["flights"])
    assert metrics.uav_steps == active
    flights = mjc.traffic.FlightRecords.concatenate(records)
    assert flights.departed.sum() > 2
    bad = np.isin(flights.outcome, VIOLATED)
    for w in range(2):
        ends = flights.end[bad & (flights.world == w)]
        if len(ends):
            assert 0 < metrics.first_violation[w] <= ends.min()
