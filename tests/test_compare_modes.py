"""eval/compare_modes.py on a few episodes: the ideal preset is kinematic mode to rounding,
the realistic one departs from it, and --policy flies the checkpoint it names."""

import csv
import dataclasses

import numpy as np
import pytest
import torch

import mjcorridor as mjc
from mjcorridor.evaluation import compare_modes
from mjcorridor.observations import layout
from mjcorridor.transrl import ModelConfig, TransRLNet, save_checkpoint
from mjcorridor.transrl.checkpoint import env_config_to_dict

RATES = ("arrival_rate", "collision_rate", "breach_rate", "obstacle_rate", "timeout_rate",
         "mean_travel_time")


def read(path):
    return list(csv.DictReader(path.open()))


@pytest.fixture(scope="module")
def scripted_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("compare")
    compare_modes.main(["--episodes", "4", "--num-worlds", "2", "--divergence-worlds", "2",
                        "--out", str(out)])
    return out


def test_writes_the_table_csv_and_plot(scripted_run):
    rows = read(scripted_run / "compare.csv")
    assert [(r["mode"], r["preset"]) for r in rows] == [
        ("kinematic", ""), ("physics", "ideal"), ("physics", "realistic")]
    assert all(int(r["episodes"]) == 4 for r in rows)
    for r in rows:
        shares = [float(r[k]) for k in RATES[:5]]
        assert all(0.0 <= x <= 1.0 for x in shares) and sum(shares) == pytest.approx(1.0)
    md = (scripted_run / "compare.md").read_text()
    assert "| physics | realistic |" in md and "| kinematic | - |" in md
    assert (scripted_run / "divergence.png").stat().st_size > 5000


def test_ideal_preset_equals_kinematic_mode_and_realistic_departs(scripted_run):
    rows = {r["preset"]: r for r in read(scripted_run / "compare.csv")}
    assert all(rows["ideal"][k] == rows[""][k] for k in RATES)
    div = read(scripted_run / "divergence.csv")
    series = {p: [r for r in div if r["preset"] == p] for p in ("ideal", "realistic")}
    flown = {p: [r for r in s if int(r["flying_in_both"]) > 0] for p, s in series.items()}
    assert len(flown["ideal"]) > 10 and int(flown["ideal"][0]["flying_in_both"]) == 2 * 5
    assert max(float(r["max_distance"]) for r in flown["ideal"]) < 1e-9
    # actuator lag 0.1 and drag: the physics UAV trails by a visible distance
    assert max(float(r["mean_distance"]) for r in flown["realistic"]) > 1e-2
    assert float(flown["realistic"][0]["max_distance"]) == 0.0     # same spawn


def test_policy_option_flies_the_checkpoint_and_preset_picks_the_physics(tmp_path):
    torch.manual_seed(0)
    config = mjc.EnvConfig()
    net = TransRLNet(ModelConfig())
    path = save_checkpoint(tmp_path / "tiny.pt", {
        "model": net.state_dict(), "model_config": dataclasses.asdict(ModelConfig()),
        "env_config": env_config_to_dict(config), "layout": layout(config.observation),
        "args": {}})
    out = tmp_path / "out"
    compare_modes.main(["--policy", str(path), "--preset", "realistic", "--episodes", "2",
                        "--num-worlds", "2", "--divergence-worlds", "1", "--route", "c",
                        "--out", str(out)])
    rows = read(out / "compare.csv")
    assert [(r["mode"], r["preset"]) for r in rows] == [("kinematic", ""),
                                                         ("physics", "realistic")]
    direct = mjc.evaluate(mjc.load_policy(path), "c", 5, 2, seed=0, num_worlds=2)
    scripted = mjc.evaluate(mjc.ScriptedPolicy(), "c", 5, 2, seed=0, num_worlds=2)
    assert direct.arrival_rate != scripted.arrival_rate      # the untrained net does worse
    for k in RATES:
        assert np.isclose(float(rows[0][k]), getattr(direct, k), equal_nan=True), k
    assert {r["preset"] for r in read(out / "divergence.csv")} == {"realistic"}


def test_a_scenario_sets_route_obstacles_and_observation_in_both_modes(tmp_path):
    out = tmp_path / "l21"
    compare_modes.main(["--scenario", "htransrl-l21", "--num-uavs", "6", "--preset", "ideal",
                        "--episodes", "2", "--num-worlds", "2", "--divergence-worlds", "1",
                        "--out", str(out)])
    rows = {r["preset"]: r for r in read(out / "compare.csv")}
    assert all(rows["ideal"][k] == rows[""][k] for k in RATES)       # ideal = kinematic
    assert sum(float(rows[""][k]) for k in RATES[:5]) == pytest.approx(1.0)
    assert "scenario htransrl-l21, N = 6" in (out / "compare.md").read_text()


@pytest.mark.parametrize("extra, message", [
    (["--route", "cttc"], "do not also give --route"),
    (["--no-test"], "do not also give --test/--no-test")])
def test_a_scenario_refuses_its_own_route_options(tmp_path, capsys, extra, message):
    with pytest.raises(SystemExit) as err:
        compare_modes.main(["--scenario", "htransrl-l21", *extra, "--out", str(tmp_path)])
    assert err.value.code == 2 and message in capsys.readouterr().err


def test_safety_option_flies_the_filter_in_every_mode(tmp_path):
    """--safety cbf: each row says so and counts interventions; the ideal preset still
    equals kinematic mode (the filter reads the same states); the table shows the filter."""
    compare_modes.main(["--episodes", "2", "--num-worlds", "2", "--divergence-worlds", "1",
                        "--num-uavs", "3", "--preset", "ideal", "--scenario", "htransrl-l20",
                        "--safety", "cbf", "--out", str(tmp_path)])
    rows = {r["preset"]: r for r in read(tmp_path / "compare.csv")}
    assert {r["safety"] for r in rows.values()} == {"cbf"}
    assert float(rows[""]["intervention_rate"]) > 0.0
    assert all(rows["ideal"][k] == rows[""][k] for k in (*RATES, "intervention_rate"))
    md = (tmp_path / "compare.md").read_text()
    assert "safety filter cbf" in md.splitlines()[0] and "| intervention rate |" in md


def test_a_table_of_rows_without_a_filter_keeps_its_columns(tmp_path):
    rows = [{"mode": "kinematic", "preset": "", "episodes": 2, "num_uavs": 3,
             **{k: 0.0 for k in RATES}, "arrival_rate": 1.0}]
    compare_modes.write_csv(tmp_path / "c.csv", compare_modes.RATE_COLUMNS, rows)
    assert "safety" not in read(tmp_path / "c.csv")[0]
    assert "intervention" not in compare_modes.markdown(rows, "title")
