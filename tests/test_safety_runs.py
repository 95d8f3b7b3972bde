"""`mjcorridor safety` (evaluation/safety_runs.py): the cells measured as evaluate() measures
them on either backend, and --sweep's CSV, tables and plot of arrival and violations
against N, with and without the filter, at a tiny size."""

from __future__ import annotations

import csv

import numpy as np
import pytest

import mjcorridor as mjc
from mjcorridor import kernels
from mjcorridor.evaluation import safety_runs
from mjcorridor.evaluation.intervals import count_of, wilson

TINY = {"where": "htransrl-l21", "policy": "scripted", "safety": "none", "num_uavs": 3,
        "episodes": 2, "seed": 7}


def test_a_scenario_cell_is_evaluates_run_of_the_scenario():
    """run() builds the scenario's route, config and test mode itself (for the backend):
    the same rates as evaluate(scenario=...) of the same episodes."""
    row, minima = safety_runs.run(TINY)
    policy = mjc.ScriptedPolicy(mjc.scenario("htransrl-l21").config)
    result = mjc.evaluate(policy, scenario="htransrl-l21", num_uavs=3, episodes=2, seed=7,
                          num_worlds=2, progress=False)
    for name in ("arrival_rate", "collision_rate", "obstacle_rate", "breach_rate",
                 "timeout_rate", "mean_travel_time", "min_pair", "min_wall"):
        assert row[name] == getattr(result, name), name
    assert row["violation_rate"] == pytest.approx(
        result.collision_rate + result.obstacle_rate + result.breach_rate)
    assert set(minima) == {"pair", "wall", "obstacle"} and len(minima["pair"]) == 2


@pytest.mark.skipif(not kernels.AVAILABLE, reason="numba is not installed")
def test_the_numba_backend_gives_the_numpy_row():
    cell = {**TINY, "safety": "cbf"}
    numpy_row, _ = safety_runs.run(cell, "numpy")
    numba_row, _ = safety_runs.run(cell, "numba")
    numpy_row.pop("seconds"), numba_row.pop("seconds")
    # repr: exact for floats (they round-trip) and equal for NaN
    assert {k: repr(v) for k, v in numba_row.items()} == {k: repr(v)
                                                           for k, v in numpy_row.items()}


def test_sweep_cells_are_every_place_policy_mode_and_n():
    todo = safety_runs.sweep_cells([5, 12], 3, ["none", "cbf"])
    expected = [(place, policy, mode, n) for place, chosen in safety_runs.SWEEP.items()
                for policy in chosen for mode in ("none", "cbf") for n in (5, 12)]
    assert [(c["where"], c["policy"], c["safety"], c["num_uavs"]) for c in todo] == expected
    # the same episodes with and without the filter, at every N: the place's seed
    assert all(c["seed"] == safety_runs.SEEDS[c["where"]] and c["episodes"] == 3
               for c in todo)
    only = safety_runs.sweep_cells([5], 3, ["cbf"], where=["cttc"])
    assert [(c["where"], c["policy"]) for c in only] == [("cttc", "transrl-4")]


def test_sweep_writes_a_consistent_csv_tables_and_plot_and_resumes(tmp_path, capsys):
    argv = ["--episodes", "2", "--where", "cttc", "--backend", "numpy", "--out", str(tmp_path)]
    safety_runs.main(["--sweep", "2", *argv])
    assert "[2/2]" in capsys.readouterr().out
    safety_runs.main(["--sweep", "3", "2", *argv])     # the N = 2 rows are read back
    assert "[2/2]" in capsys.readouterr().out
    rows = list(csv.DictReader((tmp_path / "sweep.csv").open()))
    assert [(r["safety"], int(r["num_uavs"])) for r in rows] == [
        ("none", 2), ("cbf", 2), ("none", 3), ("cbf", 3)]
    for r in rows:
        uavs = int(r["num_uavs"]) * int(r["episodes"])
        rate = {k: float(r[f"{k}_rate"]) for k in ("arrival", "collision", "obstacle",
                                                   "breach", "timeout", "violation")}
        # each UAV ends in exactly one outcome; a violation is a collision, hit or breach
        assert sum(rate[k] for k in ("arrival", "collision", "obstacle", "breach",
                                     "timeout")) == pytest.approx(1.0)
        assert rate["violation"] == pytest.approx(rate["collision"] + rate["obstacle"]
                                                  + rate["breach"])
        for name in ("arrival", "violation"):
            low, high = float(r[f"{name}_rate_low"]), float(r[f"{name}_rate_high"])
            assert (low, high) == pytest.approx(wilson(count_of(rate[name], uavs), uavs))
            assert low <= rate[name] <= high
        if r["safety"] == "none":
            assert float(r["intervention_rate"]) == 0.0
    text = (tmp_path / "sweep.md").read_text()
    assert "| cttc: transrl-4+cbf | " in text and "| policy \\ N | 2 | 3 |" in text
    assert (tmp_path / "sweep.png").stat().st_size > 0
    before = (tmp_path / "sweep.csv").read_text()
    safety_runs.main(["--sweep", "2", "3", *argv])     # every cell is there: none run
    assert "[1/" not in capsys.readouterr().out
    assert (tmp_path / "sweep.csv").read_text() == before


def test_the_default_cells_write_their_table_and_minima(tmp_path, capsys):
    safety_runs.main(["--where", "cttc", "--cttc-episodes", "1", "--backend", "numpy",
                      "--out", str(tmp_path)])
    rows = list(csv.DictReader((tmp_path / "safety.csv").open()))
    assert [(r["where"], r["policy"], r["safety"], r["num_uavs"], r["episodes"], r["seed"])
            for r in rows] == [("cttc", "transrl-4", "cbf", "5", "1", "2905")]
    minima = np.load(tmp_path / "minima.npz")
    assert sorted(minima) == [f"cttc|transrl-4|cbf|5|1|2905|{kind}"
                              for kind in ("obstacle", "pair", "wall")]
    assert minima["cttc|transrl-4|cbf|5|1|2905|pair"].shape == (1,)
    assert "| cttc | transrl-4 | cbf | 5 | 1 |" in (tmp_path / "safety.md").read_text()
    assert not (tmp_path / "cdf.png").exists()       # the CDF is of the htransrl cells


@pytest.mark.parametrize(("argv", "match"), [
    (["--sweep", "0"], "--sweep: must be >= 1"),
    (["--sweep", "5", "--cttc-episodes", "3"], "--cttc-episodes is not an option of --sweep"),
    (["--sweep", "5", "--where", "htransrl-l20"], "leave no --sweep cell"),
    (["--sweep", "5", "--modes", "off"], "invalid choice"),
])
def test_bad_sweep_options_are_refused_in_one_line(tmp_path, capsys, argv, match):
    out = tmp_path / "out"
    with pytest.raises(SystemExit):
        safety_runs.main([*argv, "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert match in err[-1]
    assert not out.exists()
