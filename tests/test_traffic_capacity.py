"""eval/capacity.py: the bisection finds a known threshold (past the old grid's 2.0 too),
the sweep walks its grid, writes its files and resumes (and recomputes stale cells), a cell
is the same on both step backends and equals evaluate's run of it, its safety metrics are a
plain loop's over the step's info, bad options are one error line."""

import csv
import json
import math

import numpy as np
import pytest

import mjcorridor as mjc
from mjcorridor import kernels
from mjcorridor.evaluation import capacity, safety_metrics
from mjcorridor.evaluation.capacity import Settings, bisection, capacities, grid_bracket, grid_walk
from mjcorridor.spawn import spawn_offsets

SETTINGS = Settings(worlds=2, horizon=100, warmup=10, cooldown=30, uavs=None, seed=0,
                    target=0.99, max_delay=10.0, resolution=0.01, beyond=2)


def synthetic_row(rate: float, threshold: float, route="cttc", policy="scripted") -> dict:
    """A cell whose loss is 0.4% below the threshold inflow and rises by 5% per unit past
    it (crossing 1% just above it), with a small delay."""
    loss = 0.004 + (0.006 + 0.05 * (rate - threshold) if rate > threshold else 0.0)
    cell = SETTINGS.cell(policy, policy, route, rate)
    return {**cell.__dict__, "arrival_rate": 1.0 - loss, "mean_delay": 0.5,
            "loss_rate": loss}


@pytest.mark.parametrize("threshold", [0.0137, 0.737, 1.2345, 3.3, 7.1])
def test_bisection_on_a_synthetic_loss_curve_finds_the_threshold(threshold):
    grid = capacity.RATES
    rows, cells_run = [], 0
    while True:
        found, todo = capacities(rows, [("scripted", "cttc")], SETTINGS, grid)
        if not todo:
            break
        assert len(todo) == 1                            # one pair: one cell per round
        rows.append(synthetic_row(todo[0].rate, threshold))
        cells_run += 1
    lo, hi, converged = found[("scripted", "cttc")]
    assert converged and lo <= threshold < hi and hi - lo <= SETTINGS.resolution
    grid_run = sum(r["rate"] in grid for r in rows)
    assert grid_run == sum(rate <= threshold for rate in grid) + min(   # beyond = 2 failures
        2, sum(rate > threshold for rate in grid))
    width = min(r for r in grid if r > threshold) - max([0.0, *(r for r in grid
                                                             if r <= threshold)])
    assert cells_run - grid_run <= math.ceil(math.log2(width / SETTINGS.resolution)) + 1


def test_the_default_grid_goes_on_past_two_per_step_up_to_the_entry_ceiling():
    assert max(capacity.RATES) > 2.0 and list(capacity.RATES) == sorted(capacity.RATES)
    # the entry disc launches from each spawn point at most once in the steps a UAV leaving
    # it at rest at a_max needs to clear it: the grid's top lies below that ceiling
    config = mjc.EnvConfig()
    lim = config.limits
    clear = lim.d_safe + 0.5 * lim.a_max * lim.dt ** 2
    steps = math.ceil(math.sqrt(2 * clear / lim.a_max) / lim.dt)
    points = len(spawn_offsets(config.corridors.radius, config.spawn))
    assert (points, steps) == (19, 2)
    assert capacity.CEILING == points / steps and max(capacity.RATES) < capacity.CEILING


def test_grid_walk_and_bracket_edge_cases():
    grid = (0.1, 0.2, 0.4)
    assert grid_walk(grid, {}, 2) == 0.1
    assert grid_walk(grid, {0.1: True}, 2) == 0.2
    assert grid_walk(grid, {0.1: False, 0.2: False}, 2) is None         # stopped early
    assert grid_walk(grid, {0.1: False, 0.2: True}, 2) == 0.4
    assert grid_bracket({0.1: True, 0.2: True, 0.4: True}) == (0.4, None)  # passes all
    assert grid_bracket({0.1: False, 0.2: False}) == (0.0, 0.1)             # fails all
    assert grid_bracket({0.1: True, 0.2: False, 0.4: True}) == (0.1, 0.2)   # first failure
    assert bisection(0.1, 0.2, 0.05, {}) == (0.1, 0.2, 0.15)
    assert bisection(0.1, 0.2, 0.05, {0.15: True}) == (0.15, 0.2, None)


def test_a_cell_passes_on_arrival_and_a_bounded_queue():
    row = {"arrival_rate": 0.995, "mean_delay": 3.0}
    assert SETTINGS.passes(row)
    assert not SETTINGS.passes({**row, "arrival_rate": 0.989})
    assert not SETTINGS.passes({**row, "mean_delay": 10.5})
    assert not SETTINGS.passes({**row, "mean_delay": float("nan")})


def test_auto_slots_grow_with_inflow_and_route_length():
    assert capacity.auto_slots(0.5, "cttc") == math.ceil(1.5 * 0.5 * 16 * 4) + 8
    assert capacity.auto_slots(0.5, "htransrl-l21") == math.ceil(1.5 * 0.5 * 16 * 10) + 8


def sweep(out, *extra):
    return capacity.main(["--routes", "cttc", "--policies", "scripted", "--rates", "0.2", "0.4",
                          "--worlds", "2", "--horizon", "160", "--warmup", "10",
                          "--cooldown", "80", "--resolution", "0.1", "--workers", "1",
                          "--out", str(out), *extra])


def test_tiny_sweep_writes_tables_and_plot_and_resumes(tmp_path, monkeypatch, capsys):
    found = sweep(tmp_path)
    lo, hi, converged = found[("scripted", "cttc")]
    assert converged
    for name in ("capacity.csv", "capacities.csv", "capacity.md"):
        assert (tmp_path / name).stat().st_size > 100
    assert (tmp_path / "capacity.png").stat().st_size > 5000
    rows = list(csv.DictReader((tmp_path / "capacity.csv").open()))
    assert {float(r["rate"]) for r in rows} >= {0.2, 0.4}
    for r in rows:
        rates = [float(r[k]) for k in ("arrival_rate", "collision_rate", "breach_rate",
                                       "obstacle_rate", "timeout_rate", "unfinished_rate")]
        assert sum(rates) == pytest.approx(1.0)
    summary = list(csv.DictReader((tmp_path / "capacities.csv").open()))
    assert [(s["route"], s["policy"]) for s in summary] == [("cttc", "scripted")]
    assert "| cttc | scripted |" in (tmp_path / "capacity.md").read_text()
    # a rerun computes nothing; with one cell lost it computes exactly that one again
    ran = []
    real = capacity.run_todo
    monkeypatch.setattr(capacity, "run_todo", lambda todo, *a: ran.extend(todo) or real(
        todo, *a))
    assert sweep(tmp_path) == found and not ran
    lost = sorted((tmp_path / "cells").glob("*.json"))[0]
    lost.unlink()
    assert sweep(tmp_path) == found
    assert [c.key for c in ran] == [lost.stem]
    # a cell of another policy file or scenario (its fingerprint differs) is not used but
    # computed again; one without a fingerprint (written before they were kept) is used
    stale, old = sorted((tmp_path / "cells").glob("*.json"))[:2]
    for path, change in ((stale, {"fingerprint": "0" * 16}), (old, {"fingerprint": None})):
        row = {**json.loads(path.read_text()), **change}
        path.write_text(json.dumps({k: v for k, v in row.items() if v is not None}))
    ran.clear()
    capsys.readouterr()
    assert sweep(tmp_path) == found
    printed = capsys.readouterr().out
    assert [c.key for c in ran] == [stale.stem]
    assert "1 cell stale (their policy file or scenario changed since)" in printed
    assert "note: 1 cell in" in printed and "has no fingerprint" in printed
    assert json.loads(stale.read_text())["fingerprint"] == capacity.pair_fingerprint(
        "scripted", "cttc")


@pytest.mark.parametrize("extra, message", [
    (["--target", "1.5"], "--target must be in (0, 1]"),
    (["--warmup", "100", "--cooldown", "60"], "must leave part of --horizon"),
    (["--rates", "-1"], "must be > 0"),
    (["--policies", "nothere.pt"], "policy file nothere.pt does not exist"),
    (["--routes", "cxtc"], "--routes cxtc"),
    (["--safety", "qp"], "argument --safety: invalid choice: 'qp'"),
    (["--backend", "jax"], "argument --backend: invalid choice: 'jax'"),
])
def test_bad_options_are_one_error_line(tmp_path, capsys, extra, message):
    with pytest.raises(SystemExit) as exit_info:
        sweep(tmp_path, *extra)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and message in err[0]


def test_a_policy_whose_layout_does_not_fit_a_scenario_is_skipped_with_a_note():
    fit, notes = capacity.fitting([("assets/policies/transrl-4.pt", "htransrl-l21"),
                                   ("scripted", "htransrl-l21")])
    assert fit == [("scripted", "htransrl-l21")]
    assert len(notes) == 1 and "transrl-4 on htransrl-l21: skipped" in notes[0]


def test_route_letters_are_the_route_alone_with_the_policys_own_observation():
    policy, spec, config, test = capacity.flow_setup("assets/policies/transrl-obstacles.pt",
                                                     "cttc", 0.3, 200)
    assert (spec, test, config.obstacles.count) == ("cttc", True, 0)
    assert config.observation == policy.env_config.observation
    assert policy.env_config.obstacles.count == 7   # trained with them, flown without
    assert (config.traffic.rate, config.traffic.horizon, config.traffic.continuous) == (
        0.3, 200, True)
    _, spec, config, _ = capacity.flow_setup("assets/policies/transrl-obstacles.pt",
                                             "htransrl-l21", 0.3, 200)
    assert (spec, config.obstacles.count) == ("cttcttcttc", 7)
    _, _, config, _ = capacity.flow_setup("scripted", "cttc", 0.3, 200)
    assert config.obstacles.count == 0 and not config.observation.token_types


@pytest.mark.ray
def test_ray_sweep_gives_the_same_cells_as_local_processes(tmp_path):
    pytest.importorskip("ray", reason="needs the [distributed] extra")
    from mjcorridor.evaluation.ray_backend import LOCAL, cluster
    sweep(tmp_path / "local")
    with cluster(LOCAL, 2):
        sweep(tmp_path / "ray", "--ray")
    local = sorted((tmp_path / "local" / "cells").glob("*.json"))
    remote = sorted((tmp_path / "ray" / "cells").glob("*.json"))
    assert [p.name for p in local] == [p.name for p in remote] and local
    for a, b in zip(local, remote, strict=True):
        assert a.read_bytes() == b.read_bytes(), a.name
    assert ((tmp_path / "local" / "capacity.csv").read_bytes()
            == (tmp_path / "ray" / "capacity.csv").read_bytes())


def test_numba_missing_is_one_error_line(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(kernels, "AVAILABLE", False)
    with pytest.raises(SystemExit):
        sweep(tmp_path, "--backend", "numba")
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--backend: backend 'numba' needs numba" in err[0]
    assert capacity.default_backend() == "numpy"


SMALL = Settings(worlds=2, horizon=70, warmup=15, cooldown=25, uavs=None, seed=3,
                 target=0.99, max_delay=10.0, resolution=0.1)


def test_a_cell_is_evaluates_run_of_it_on_either_backend():
    """--safety none: the flow columns are those mjc.evaluate gives for the same worlds,
    seed and flights (the rows of the sweep before the backend and safety options); numba
    gives the same row as numpy, bit for bit."""
    source = "assets/policies/transrl-obstacles.pt"
    cell = SMALL.cell("transrl-obstacles", source, "cttc", 1.2)
    assert cell.key == ("transrl-obstacles_cttc_r1.200000_n124_w2_h70-15-25_s3")
    row = capacity.run_cell(cell, "numpy")
    policy, spec, config, test = capacity.flow_setup(source, "cttc", 1.2, 70)
    flow = mjc.evaluate(policy, route=spec, num_uavs=cell.uavs, episodes=2, seed=3,
                        test=test, config=config, num_worlds=2, warmup=15, cooldown=25,
                        progress=False).as_dict()
    assert row["measured"] > 50
    for k in capacity.COLUMNS:
        assert row[k] == flow[k] or (math.isnan(row[k]) and math.isnan(flow[k])), k
    assert row["safety"] == "none"
    assert (row["intervention_rate"], row["mean_correction"], row["infeasible_steps"]) == (
        0.0, 0.0, 0)
    if kernels.AVAILABLE:
        assert capacity.run_cell(cell, "numba") == row


class Recording(safety_metrics.SafetyMetrics):
    """SafetyMetrics that keeps, at each update, copies of what a plain loop needs."""

    steps: list = []

    def update(self, batch, info):
        measured = info["active"].copy()    # not a slot whose flight ended: it is requeued
        measured[info["flights"].world, info["flights"].slot] = False
        Recording.steps.append({
            "active": info["active"].copy(), "measured": measured,
            "safety": {k: v.copy() for k, v in
                                                        info["safety"].items()},
            "positions": np.array(batch.positions), "corridor": batch.current_corridor.copy(),
            "obstacles": np.array(batch.obstacle_positions),
            "routes": [batch.packed_routes.route(b) for b in range(batch.num_worlds)]})
        super().update(batch, info)


def plain_safety(steps: list, radius: float, obstacle_radius: float) -> dict:
    """The safety columns by loops over UAV-steps and pairs."""
    flown = changed = infeasible = recovering = 0
    correction = 0.0
    low = {"pair": math.inf, "wall": math.inf, "obstacle": math.inf}
    for st in steps:
        worlds, slots = st["active"].shape
        for b in range(worlds):
            for i in range(slots):
                if not st["active"][b, i]:
                    continue
                flown += 1
                changed += bool(st["safety"]["changed"][b, i])
                infeasible += bool(st["safety"]["infeasible"][b, i])
                recovering += bool(st["safety"]["recovering"][b, i])
                correction += float(st["safety"]["correction"][b, i])
                if not st["measured"][b, i]:
                    continue
                p = st["positions"][b, i]
                corridor = st["routes"][b].corridors[st["corridor"][b, i]]
                low["wall"] = min(low["wall"], -float(corridor.wall_distance(p)))
                for q in st["obstacles"][b]:
                    low["obstacle"] = min(low["obstacle"],
                                          float(np.linalg.norm(p - q)) - obstacle_radius)
                for j in range(slots):
                    d = float(np.linalg.norm(st["positions"][b, j] - p))
                    if j != i and st["measured"][b, j] and d < radius:
                        low["pair"] = min(low["pair"], d)
    return {"intervention_rate": changed / flown, "mean_correction": correction / flown,
            "infeasible_steps": infeasible, "infeasible_rate": infeasible / flown,
            "recovering_rate": recovering / flown, "uav_steps": flown,
            **{f"min_{k}": v for k, v in low.items()}}


@pytest.mark.parametrize("mode", ["cbf", "rta"])
def test_a_filtered_cells_safety_metrics_are_a_plain_loops_over_its_steps(monkeypatch, mode):
    monkeypatch.setattr(safety_metrics, "SafetyMetrics", Recording)
    Recording.steps = []
    settings = Settings(**{**SMALL.__dict__, "safety": mode})
    cell = settings.cell(capacity.label("scripted", mode), "scripted", "htransrl-l21", 0.35)
    assert cell.policy == f"scripted+{mode}" and cell.key.startswith(f"scripted+{mode}_")
    row = capacity.run_cell(cell, "numpy")
    assert len(Recording.steps) == SMALL.horizon - SMALL.warmup     # from the warm-up on
    config = capacity.flow_setup("scripted", "htransrl-l21", 0.35, 70, mode)[2]
    assert config.safety.mode == mode
    want = plain_safety(Recording.steps, config.observation.sensing_radius,
                        config.obstacles.radius)
    assert want["uav_steps"] > 500 and want["intervention_rate"] > 0
    for k, v in want.items():
        assert row[k] == pytest.approx(v, rel=1e-12, abs=1e-12), k


def test_a_filtered_sweep_names_its_rows_and_tables_show_every_settled_pair(tmp_path,
                                                                            monkeypatch):
    sweep(tmp_path)
    sweep(tmp_path, "--safety", "cbf", "--rates", "0.4")
    rows = list(csv.DictReader((tmp_path / "capacity.csv").open()))
    assert {(r["policy"], r["safety"]) for r in rows} == {("scripted", "none"),
                                                          ("scripted+cbf", "cbf")}
    for r in rows:
        assert 0.0 <= float(r["intervention_rate"]) <= 1.0
        assert float(r["min_wall"]) <= mjc.EnvConfig().corridors.radius
        if r["safety"] == "none":
            assert float(r["intervention_rate"]) == 0.0 and int(r["infeasible_steps"]) == 0
    summary = list(csv.DictReader((tmp_path / "capacities.csv").open()))
    assert {s["policy"] for s in summary} == {"scripted", "scripted+cbf"}
    text = (tmp_path / "capacity.md").read_text()
    assert "| cttc | scripted+cbf |" in text and "| intervened |" in text
    # --no-run: the tables of the cells there, a grid not walked to its end shown as such
    monkeypatch.setattr(capacity, "run_todo", lambda *a: pytest.fail("--no-run ran cells"))
    found = sweep(tmp_path, "--no-run", "--rates", "0.2", "0.4", "7.5")
    assert found[("scripted", "cttc")][2] is False
    assert "(sweep not finished) |" in (tmp_path / "capacity.md").read_text()
