"""`mjcorridor weather` (evaluation/weather_runs.py): the robustness cells at a tiny size, the
SI scenarios they fly, their shared seeds, calm cells against evaluate() without weather,
the three files and the one-line refusals; `mjcorridor compare --weather`."""

from __future__ import annotations

import csv
from dataclasses import replace

import numpy as np
import pytest

import mjcorridor as mjc
from mjcorridor import cli
from mjcorridor.config import (
    DELIVERY_SCALE,
    DELIVERY_SPEED_SCALE,
    EnvConfig,
    PhysicsConfig,
    WeatherConfig,
)
from mjcorridor.evaluation import compare_modes, weather_runs
from mjcorridor.networks import network

CELL = {"where": "htransrl-l21", "units": "paper", "mode": "kinematic", "policy": "scripted",
        "safety": "none", "intensity": "none", "gust_rate": 0.0, "num_uavs": 3, "episodes": 2,
        "seed": 11}
RATES = ("arrival_rate", "collision_rate", "obstacle_rate", "breach_rate", "timeout_rate",
         "mean_travel_time")


@pytest.mark.parametrize("body", ["point", "quadrotor"])
def test_si_config_of_the_default_config_is_the_delivery_regime(body):
    assert weather_runs.si_config(EnvConfig(), body) == EnvConfig.delivery(body)


def test_the_si_scenario_scales_the_scenarios_own_sections():
    paper = mjc.scenario("htransrl-l21").config
    si = weather_runs.si_config(paper)
    k = DELIVERY_SCALE
    assert si.limits == EnvConfig.delivery().limits and si.weather.units == "si"
    assert si.observation.sensing_radius == k * paper.observation.sensing_radius
    assert (si.observation.max_neighbors, si.observation.obstacle_slots) == (
        paper.observation.max_neighbors, paper.observation.obstacle_slots)
    assert si.observation.token_types
    assert (si.obstacles.static, si.obstacles.mobile) == (4, 3)
    assert si.obstacles.jitter == k * paper.obstacles.jitter
    assert si.obstacles.speed_max == DELIVERY_SPEED_SCALE * paper.obstacles.speed_max


def test_a_scaled_network_has_every_length_times_k():
    net = network("net-diamond")
    big = weather_runs.scaled_network(net, DELIVERY_SCALE)
    np.testing.assert_allclose(big.disc_center, DELIVERY_SCALE * net.disc_center)
    np.testing.assert_allclose(big.disc_radius, DELIVERY_SCALE * net.disc_radius)
    np.testing.assert_allclose(big.disc_normal, net.disc_normal)
    assert big.paths == net.paths and big.entry_disc == net.entry_disc


def test_the_paper_point_drag_keeps_the_si_drag_time_constant():
    """m / k_b of the paper's point body in paper time units (0.75 s each) is the SI point
    body's m / k_b in seconds (4.6 s)."""
    si = PhysicsConfig.delivery("point")
    seconds_per_step = DELIVERY_SCALE / DELIVERY_SPEED_SCALE
    paper = weather_runs.physics_for("point", "paper")
    assert paper.mass / paper.body_drag * seconds_per_step == pytest.approx(
        si.mass / si.body_drag)
    assert weather_runs.physics_for("point", "si") is None
    assert weather_runs.physics_for("kinematic", "paper") is None
    quad = weather_runs.physics_for("quadrotor", "paper")
    assert quad.body == "quadrotor" and quad.rotor_drag > 0 and quad.drag == 0


def test_cells_of_a_place_share_the_seed_and_their_first_state():
    """Every cell of a place flies its seed: the same routes, spawns and obstacles for each
    policy, filter and weather (so cells differ only by what they name)."""
    weather = weather_runs.weather_axis(["none", "severe"], [0.05])
    assert weather == [("none", 0.0), ("severe", 0.0), ("none", 0.05)]
    todo = weather_runs.cells(["htransrl-l21"], ["kinematic"], ["paper"], weather, 2, 3)
    assert len(todo) == 2 * 2 * 3
    assert {c["seed"] for c in todo} == {weather_runs.SEEDS["htransrl-l21"]}
    starts = []
    for cell in (todo[0], todo[-1]):         # scripted in calm air, transrl-obstacles in gusts
        _, route, config, mode = weather_runs.setup(cell)
        batch = mjc.CorridorBatch(2, 3, route, mode, config=config, test=True)
        batch.reset(seed=cell["seed"])
        starts.append((batch.positions.copy(), batch.obstacle_positions.copy()))
    np.testing.assert_array_equal(starts[0][0], starts[1][0])
    np.testing.assert_array_equal(starts[0][1], starts[1][1])


@pytest.mark.parametrize("units", ["paper", "si"])
def test_a_calm_cell_is_evaluate_without_weather(units):
    row = weather_runs.run({**CELL, "units": units})
    preset = mjc.scenario("htransrl-l21")
    config = preset.config if units == "paper" else weather_runs.si_config(preset.config)
    policy = mjc.ScriptedPolicy(config, weather_runs.setup({**CELL, "units": units})[0].gains)
    result = mjc.evaluate(policy, preset.route, 3, 2, seed=11, test=True, config=config,
                          num_worlds=2, progress=False)
    for name in RATES:
        assert row[name] == getattr(result, name), name
    assert row["violation_rate"] == pytest.approx(
        result.collision_rate + result.obstacle_rate + result.breach_rate)
    low, high = row["arrival_rate_low"], row["arrival_rate_high"]
    assert low <= row["arrival_rate"] <= high


def test_the_weather_reaches_a_cell():
    """A cell's env flies its weather in its units, at the figure's altitude."""
    for units in ("paper", "si"):
        cell = {**CELL, "units": units, "intensity": "moderate", "gust_rate": 0.05}
        _, _, config, _ = weather_runs.setup(cell)
        assert config.weather == WeatherConfig(intensity="moderate", altitude=90.0,
                                               gust_rate=0.05, gust_amplitude=5.0,
                                               gust_length=30.0, units=units)


def test_a_trained_policy_flies_the_si_regime_on_its_own_layout():
    policy, _, config, _ = weather_runs.setup({**CELL, "units": "si",
                                               "policy": "transrl-obstacles"})
    assert isinstance(policy, weather_runs.SIPolicy)
    assert config.observation.position_scale == (
        DELIVERY_SCALE * mjc.scenario("htransrl-l21").config.observation.position_scale)
    batch = mjc.CorridorBatch(1, 3, "cttcttcttc", config=config, test=True)
    obs, _ = batch.reset(seed=1)
    np.testing.assert_array_equal(policy.act(obs), policy.policy.act(obs))
    with pytest.raises(ValueError, match="trained with"):
        weather_runs.SIPolicy(mjc.load_policy("transrl-4"), mjc.scenario("htransrl-l21").config)


def test_the_command_writes_the_csv_table_and_plot_and_resumes(tmp_path, capsys):
    argv = ["--where", "htransrl-l21", "--modes", "kinematic", "--units", "paper", "si",
            "--intensities", "none", "light", "--gust-rates", "0.05", "--policies", "scripted",
            "--safety", "none", "--episodes", "1", "--uavs", "3", "--backend", "numpy",
            "--out", str(tmp_path)]
    weather_runs.main(argv)
    rows = list(csv.DictReader((tmp_path / "robustness.csv").open()))
    assert [(r["units"], r["intensity"], float(r["gust_rate"])) for r in rows] == [
        (u, i, g) for u in ("paper", "si") for i, g in (("none", 0), ("light", 0),
                                                        ("none", 0.05))]
    assert set(rows[0]) == set(weather_runs.COLUMNS)
    for r in rows:
        assert float(r["violation_rate"]) == pytest.approx(
            float(r["collision_rate"]) + float(r["obstacle_rate"]) + float(r["breach_rate"]))
        assert float(r["arrival_rate_low"]) <= float(r["arrival_rate"]) <= float(
            r["arrival_rate_high"])
    table = (tmp_path / "robustness.md").read_text()
    assert "### htransrl-l21, N = 3, kinematic, paper units: arrival" in table
    assert "### htransrl-l21, N = 3, kinematic, si units: violations per UAV" in table
    assert "| policy \\ weather | none | light | gusts 0.05/s |" in table
    assert (tmp_path / "robustness.png").stat().st_size > 10_000
    before = (tmp_path / "robustness.csv").read_text()
    weather_runs.main(argv)                 # every cell is there: nothing runs again
    assert (tmp_path / "robustness.csv").read_text() == before


@pytest.mark.parametrize("argv, match", [
    (["--gust-rates", "-1"], "--gust-rates: must be >= 0"),
    (["--episodes", "0"], "--episodes: must be >= 1"),
    (["--intensities", "stormy"], "--intensities: invalid choice"),
    (["--modes", "plane"], "--modes: invalid choice"),
    (["--where", "htransrl-l21", "--policies", "transrl-networks"], "leave no cell"),
])
def test_bad_options_are_one_line(tmp_path, capsys, argv, match):
    with pytest.raises(SystemExit) as caught:
        cli.run(weather_runs.main, [*argv, "--out", str(tmp_path)])
    assert caught.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error:") and match in err


def test_an_out_that_is_a_file_is_one_line(tmp_path, capsys):
    (tmp_path / "f").write_text("")
    with pytest.raises(SystemExit):
        cli.run(weather_runs.main, ["--out", str(tmp_path / "f")])
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is a file, not a folder" in err


def test_compare_flies_both_modes_in_the_weather():
    """--weather and the gust options reach every mode; physics presets get the drag the
    air acts through."""
    args = compare_modes.parse_args(["--weather", "severe", "--gust-rate", "0.02"])
    assert args.weather == WeatherConfig(intensity="severe", altitude=90.0, gust_rate=0.02,
                                         gust_amplitude=5.0, gust_length=30.0)
    setup = compare_modes.Setup("cttc", 3, 0, True, replace(EnvConfig(), weather=args.weather))
    assert compare_modes.mode_config(setup, None)[1].weather == args.weather
    for preset in ("default", "realistic", "quadrotor"):
        physics = compare_modes.mode_config(setup, preset)[1].physics
        assert physics.drag == 0 and physics.body_drag > 0, preset
    calm = compare_modes.Setup("cttc", 3, 0, True, EnvConfig())
    assert compare_modes.mode_config(calm, "realistic")[1].physics == PhysicsConfig.realistic()


def test_compare_refuses_a_bad_weather_in_one_line(capsys):
    with pytest.raises(SystemExit):
        compare_modes.parse_args(["--weather", "stormy"])
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--weather: invalid choice" in err
