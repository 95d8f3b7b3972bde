"""Traffic in the trainer (continuous episodes, per-flight statistics, its options) and in
rendering (a stream, waiting UAVs not drawn, trails of recycled slots)."""

import csv

import numpy as np
import pytest

import mjcorridor as mjc
from mjcorridor.batch import FLYING, WAITING
from mjcorridor.policies import env_config_for
from mjcorridor.render import flight_trail
from mjcorridor.training.options import Args, check_args, traffic_config
from mjcorridor.training.transrl import main as train_main


def tiny_args(out, **extra) -> Args:
    return Args(**{"corridors": 1, "num_worlds": 4, "num_uavs": 6, "rollout_steps": 16,
                   "epochs": 1, "minibatch_size": 64, "total_steps": 4 * 16 * 3, "out": str(out),
                   "checkpoint_every": 0, "validate_every": 0, "progress": False,
                   "tensorboard": False, "sync": True, "traffic": "poisson", "rate": 0.4,
                   "horizon": 20, **extra})


def test_training_with_continuous_flow_logs_flights_as_episodes(tmp_path):
    result = train_main(tiny_args(tmp_path))
    rows = list(csv.DictReader((tmp_path / "progress.csv").open()))
    assert len(rows) == 3 and result["updates"] == 3
    episodes = sum(int(r["episodes"]) for r in rows)
    # 4 worlds x 48 steps at 0.4 departures per step: the flights that ended on their own
    assert 25 < episodes < 120
    for r in rows:
        shares = [float(r[f"rate_{name}"]) for name in mjc.STATUS_NAMES[1:]]
        assert sum(shares) == pytest.approx(1.0) and float(r["rate_waiting"]) == 0.0
    policy = mjc.load_policy(result["checkpoint"])
    assert policy.env_config.traffic == mjc.TrafficConfig(schedule="poisson", rate=0.4,
                                                           continuous=True, horizon=20)
    # it flies the paper's episodes unless a config asks for traffic
    assert env_config_for(policy).traffic == mjc.TrafficConfig()
    assert isinstance(mjc.evaluate(policy, num_uavs=2, episodes=2), mjc.EvalResult)


@pytest.mark.parametrize("parallel", ["actor", "data"])
def test_the_second_process_trains_on_continuous_flow_too(tmp_path, parallel):
    result = train_main(tiny_args(tmp_path, sync=False, traffic="waves", wave_size=2,
                                  wave_interval=3, parallel=parallel))
    assert result["updates"] == 3
    assert sum(int(r["episodes"]) for r in csv.DictReader(
        (tmp_path / "progress.csv").open())) > 20


@pytest.mark.parametrize("extra, message", [
    ({"rate": 0.0}, r"^--rate must be > 0"),
    ({"horizon": 1001}, r"^--horizon must be <= T_max = 1000"),
    ({"horizon": 0}, r"^--horizon must be >= 1"),
    ({"wave_interval": 0, "traffic": "waves"}, r"^--wave-interval must be >= 1"),
    ({"uav_mix": "2,3"}, r"^--uav-mix works with --traffic together only"),
])
def test_bad_traffic_options_are_one_line(tmp_path, extra, message):
    with pytest.raises(ValueError, match=message):
        check_args(tiny_args(tmp_path, **extra))


def test_together_training_keeps_the_papers_episodes(tmp_path):
    assert traffic_config(tiny_args(tmp_path, traffic="together")) == mjc.TrafficConfig()


# ---------------------------------------------------------------------- rendering
def test_a_recycled_slots_trail_starts_where_its_flight_departed():
    positions = np.zeros((5, 2, 3))
    positions[:, 0, 0] = [7.0, 8.0, 0.0, 0.1, 0.3]      # slot 0: old flight, wait, new flight
    positions[:, 1, 0] = [1.0, 2.0, 3.0, 4.0, 5.0]      # slot 1 flies throughout
    status = np.full((5, 2), FLYING)
    status[2, 0] = WAITING
    trail = flight_trail(positions, status)
    np.testing.assert_array_equal(trail[:, 0, 0], [0.0, 0.0, 0.0, 0.1, 0.3])
    np.testing.assert_array_equal(trail[:, 1], positions[:, 1])
    loop = positions.copy()
    for i in range(2):
        waits = [t for t in range(5) if status[t, i] == WAITING]
        for t in range(waits[-1] if waits else 0):
            loop[t, i] = positions[waits[-1], i]
    np.testing.assert_array_equal(trail, loop)


@pytest.mark.gl
def test_waiting_uavs_are_not_drawn():
    from mjcorridor.render import FrameRenderer
    batch = mjc.CorridorBatch(1, 2, "cttc", seed=0, test=True)
    batch.reset()
    route = batch.routes[0]
    here = route.corridors[0].centerline(np.array([0.5]))[0]
    there = route.corridors[3].centerline(np.array([0.5]))[0]
    with FrameRenderer(route, 2, batch.config, 320, 240, "overview") as renderer:
        def frame(p, s):
            return renderer.frame(np.array([p, there]), np.array([s, FLYING])).astype(int)
        waiting_here, waiting_there = frame(here, WAITING), frame(there, WAITING)
        flying_here = frame(here, FLYING)
    assert np.array_equal(waiting_here, waiting_there)           # no UAV, no halo, anywhere
    assert np.abs(flying_here - waiting_here).max() > 60


@pytest.mark.gl
def test_render_rollout_shows_a_stream(tmp_path, capsys):
    from mjcorridor.evaluation.render_rollout import main as render_rollout
    result = render_rollout(["--traffic", "poisson", "--rate", "0.5", "--max-steps", "60",
                             "--size", "160x120", "--out", str(tmp_path / "flow.mp4"),
                             "--quiet"])
    recording = result.recording
    assert result.frames == 61 and recording.status.shape == (61, 40)
    assert (recording.status == WAITING).any() and (recording.status == FLYING).sum(1).max() > 10
    assert recording.flights.departed.sum() >= 15
    out = capsys.readouterr().out
    assert "flights departed" in out and "uav_0" not in out


def test_render_rollout_refuses_a_bad_rate(capsys):
    from mjcorridor.evaluation.render_rollout import parse_args
    with pytest.raises(SystemExit):
        parse_args(["--traffic", "poisson", "--rate", "-1"])
    assert "error: argument --rate" in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["--rate", "0.5"], "--rate: only with --traffic poisson (got --traffic together)"),
    (["--traffic", "waves", "--rate", "0.5"], "--rate: only with --traffic poisson"),
    (["--traffic", "poisson", "--wave-size", "2"], "--wave-size: only with --traffic waves"),
    (["--wave-interval", "4"], "--wave-interval: only with --traffic waves"),
])
def test_render_rollout_refuses_a_stream_option_of_another_schedule(argv, message, capsys):
    """An option that the schedule would ignore is refused, not dropped without a word."""
    from mjcorridor.evaluation.render_rollout import parse_args
    with pytest.raises(SystemExit):
        parse_args([*argv, "--out", "x.mp4"])
    assert message in capsys.readouterr().err


def test_render_rollout_stream_options_default_per_schedule():
    from mjcorridor.evaluation.render_rollout import parse_args
    waves = parse_args(["--traffic", "waves", "--wave-size", "2"])
    assert (waves.wave_size, waves.wave_interval, waves.rate) == (2, 10, 0.3)
    poisson = parse_args(["--traffic", "poisson", "--rate", "0.5"])
    assert (poisson.rate, poisson.max_steps, poisson.uavs) == (0.5, 300, 40)

