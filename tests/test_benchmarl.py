"""train/benchmarl.py: the mjcorridor tasks in BenchMARL, a 2-iteration experiment through the
Hydra entry point, the policy adapter in mjc.evaluate, and the README's SB3 + SuperSuit
example on a tiny budget (the [torchrl] extra; CI installs it, so nothing skips there)."""

import importlib
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

# train.benchmarl first: it makes BenchMARL 1.5.1 importable on torchrl 0.15 (two aliases)
if os.environ.get("CI"):
    importlib.import_module("mjcorridor.training.benchmarl")
else:
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("supersuit")
    pytest.importorskip("mjcorridor.training.benchmarl", exc_type=ImportError)

import torch  # noqa: E402
from benchmarl.algorithms import MappoConfig  # noqa: E402
from benchmarl.environments import task_config_registry  # noqa: E402
from benchmarl.experiment import Experiment  # noqa: E402
from benchmarl.models import DeepsetsConfig, MlpConfig  # noqa: E402

import mjcorridor as mjc  # noqa: E402
from mjcorridor.torchrl import GROUP, flat_dim  # noqa: E402
from mjcorridor.training.benchmarl import (  # noqa: E402
    EXPORT_FORMAT,
    PICKLED_FORMAT,
    TASKS,
    BenchMARLPolicy,
    convert,
    export_main,
    export_policy,
    get_task,
    load_policy,
    quiet_config,
)

ROOT = Path(__file__).resolve().parents[1]
TINY = dict(max_n_iters=1, on_policy_collected_frames_per_batch=40,
            on_policy_n_envs_per_worker=2, on_policy_minibatch_size=20,
            on_policy_n_minibatch_iters=1)


def tiny_experiment(folder, task, model=None, critic=None) -> Experiment:
    model = model or MlpConfig.get_from_yaml()
    return Experiment(task=task, algorithm_config=MappoConfig.get_from_yaml(),
                      model_config=model, critic_model_config=critic or model, seed=0,
                      config=quiet_config(folder, **TINY))


def test_the_tasks_are_registered_with_benchmarl():
    assert set(TASKS) == {"mjcorridor/cttc", "mjcorridor/random4", "mjcorridor/htransrl_train",
                          "mjcorridor/htransrl_l20", "mjcorridor/htransrl_l21"}
    for name, task in TASKS.items():
        assert task_config_registry[name] is task
        loaded = task.get_from_yaml()          # the YAML defaults type-check
        env = loaded.get_env_fun(2, True, 0, "cpu")()
        spec = loaded.observation_spec(env)[GROUP]
        assert list(spec.keys()) == ["observation"]
        assert spec["observation"].shape == (loaded.config["num_uavs"], flat_dim(env.config))
        assert loaded.max_steps(env) == env.config.limits.t_max
    assert get_task("random4").config["route"] == "4"
    assert get_task("htransrl_l20").config["scenario"] == "htransrl-l20"
    with pytest.raises(ValueError, match="route or a scenario"):
        get_task("cttc", scenario="paper")


def test_set_observations_train_a_deepsets_model(tmp_path):
    task = get_task("cttc", num_uavs=3, observation="set", max_steps=20)
    deepsets = DeepsetsConfig.get_from_yaml()
    experiment = tiny_experiment(tmp_path, task, deepsets, deepsets)
    spec = experiment.observation_spec[GROUP]
    k = experiment.test_env.base_env.config.observation.max_neighbors
    assert set(spec.keys()) == {"self", "tokens"}
    assert spec["tokens"].shape == (3, k, 8)     # 7 token features + the mask bit
    experiment.run()
    assert experiment.total_frames == 40
    policy = BenchMARLPolicy.from_experiment(experiment)
    batch = mjc.CorridorBatch(2, 4, "cttc", test=True)
    obs, _ = batch.reset(0)
    actions = policy.act(obs)
    assert actions.shape == (2, 4, 3) and (actions >= 0).all() and (actions <= 1).all()


def test_the_adapter_acts_as_the_benchmarl_policy_for_any_n(tmp_path):
    experiment = tiny_experiment(tmp_path, get_task("cttc", num_uavs=5, max_steps=20))
    policy = BenchMARLPolicy.from_experiment(experiment)
    env = experiment.test_env
    td = env.reset()
    from torchrl.envs.utils import ExplorationType, set_exploration_type
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        expected = experiment.policy(td.clone())[GROUP, "action"].numpy()
    obs = {"self": td[GROUP, "self"].numpy(), "neighbors": td[GROUP, "neighbors"].numpy(),
           "mask": td[GROUP, "mask"].numpy().astype(np.int8)}
    np.testing.assert_allclose(policy.act(obs), expected, atol=1e-6)
    # any other N: each UAV gets the action it would get in a group of the trained N
    three = {k: v[:, :3] for k, v in obs.items()}
    np.testing.assert_allclose(policy.act(three), expected[:, :3], atol=1e-6)
    seven = {k: np.concatenate([v, v[:, :2]], axis=1) for k, v in obs.items()}
    np.testing.assert_allclose(policy.act(seven)[:, :5], expected, atol=1e-6)
    single = {k: v[0, 0] for k, v in obs.items()}
    assert policy.act(single).shape == (3,)


@pytest.mark.slow
def test_two_iterations_on_cttc_write_a_checkpoint_and_the_policy_flies(tmp_path):
    run_dir, exported = tmp_path / "run", tmp_path / "mappo-cttc.pt"
    command = [sys.executable, "-m", "train.benchmarl", "algorithm=mappo",
               "task=mjcorridor/cttc", "experiment.max_n_iters=2",
               "experiment.on_policy_collected_frames_per_batch=200",
               "experiment.on_policy_n_envs_per_worker=4",
               "experiment.on_policy_minibatch_size=100",
               "experiment.on_policy_n_minibatch_iters=1", "experiment.evaluation=false",
               "experiment.checkpoint_at_end=true", f"hydra.run.dir={run_dir}",
               f"export={exported}"]
    out = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-3000:]
    checkpoints = list(run_dir.glob("*/checkpoints/checkpoint_400.pt"))
    assert len(checkpoints) == 1
    assert exported.exists() and exported.stat().st_size < 2_000_000
    assert exported.with_suffix(".csv").read_text().startswith("iteration,")
    with pytest.raises(ValueError, match="trust_pickle"):
        load_policy(checkpoints[0])                      # BenchMARL's checkpoints are pickles
    for source in (exported, checkpoints[0]):
        policy = load_policy(source, trust_pickle=True)
        assert isinstance(policy, mjc.Policy)
        result = mjc.evaluate(policy, num_uavs=3, episodes=4, num_worlds=4, seed=1)
        assert result.episodes == 4
        total = (result.arrival_rate + result.collision_rate + result.breach_rate
                 + result.timeout_rate + result.obstacle_rate)
        assert total == pytest.approx(1.0)
    a, b = load_policy(exported), load_policy(checkpoints[0], trust_pickle=True)
    obs, _ = mjc.CorridorBatch(2, 6, "cttc", test=True).reset(3)
    np.testing.assert_allclose(a.act(obs), b.act(obs), atol=1e-6)


@pytest.mark.parametrize("name", ["benchmarl-mappo-random4.pt", "benchmarl-ippo-random4.pt"])
def test_the_shipped_baselines_load_and_fly(name):
    path = ROOT / "assets" / "policies" / name
    assert torch.load(path, weights_only=True)["format"] == EXPORT_FORMAT   # nothing pickled
    policy = load_policy(path)
    assert policy.n_agents == 5 and policy.observation == "flat"
    result = mjc.evaluate(policy, num_uavs=6, episodes=3, num_worlds=3)
    assert result.num_uavs == 6 and result.episodes == 3


def _observations():
    batch = mjc.CorridorBatch(3, 6, "cttc", test=True)
    obs, _ = batch.reset(1)
    for _ in range(8):
        obs, *_ = batch.step(np.full((3, 6, 3), 0.5))
    return obs


def test_an_exported_policy_file_is_weights_only_and_acts_as_the_experiment(tmp_path):
    experiment = tiny_experiment(tmp_path, get_task("cttc", num_uavs=5, max_steps=20))
    path = export_policy(experiment, tmp_path / "policy.pt")
    assert torch.load(path, weights_only=True)["format"] == EXPORT_FORMAT
    obs = _observations()
    expected = BenchMARLPolicy.from_experiment(experiment).act(obs)
    np.testing.assert_allclose(load_policy(path).act(obs), expected, atol=1e-6)


def test_a_pickled_policy_file_loads_only_when_trusted_and_converts_to_the_same_actions(
        tmp_path, capsys):
    """The format of the files exported before (v1): BenchMARL's config objects pickled."""
    experiment = tiny_experiment(tmp_path, get_task("cttc", num_uavs=5, max_steps=20))
    old = tmp_path / "v1.pt"
    torch.save({"format": PICKLED_FORMAT, "task": experiment.task.name,
                "task_config": dict(experiment.task.config),
                "algorithm_config": experiment.algorithm_config,
                "model_config": experiment.model_config,
                "critic_model_config": experiment.critic_model_config, "seed": 0,
                "share_policy_params": True, "total_frames": 0,
                "policy": experiment.policy.state_dict()}, old)
    with pytest.raises(ValueError, match=r"pickled Python objects.*trust_pickle") as err:
        load_policy(old)
    assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match="trust_pickle"):
        convert(old, tmp_path / "never.pt")
    assert not (tmp_path / "never.pt").exists()
    obs = _observations()
    expected = load_policy(old, trust_pickle=True).act(obs)
    np.testing.assert_allclose(expected, BenchMARLPolicy.from_experiment(experiment).act(obs),
                               atol=1e-6)
    new = tmp_path / "v2.pt"
    export_main([str(old), str(new), "--trust-pickle"])
    assert f"policy written to {new}" in capsys.readouterr().out
    assert torch.load(new, weights_only=True)["format"] == EXPORT_FORMAT
    np.testing.assert_allclose(load_policy(new).act(obs), expected, atol=1e-6)


def test_a_policy_file_naming_a_class_outside_its_lists_is_refused(tmp_path):
    experiment = tiny_experiment(tmp_path, get_task("cttc", num_uavs=5, max_steps=20))
    path = export_policy(experiment, tmp_path / "policy.pt")
    data = torch.load(path, weights_only=True)
    for field, value in (("activation_class", {"torch.nn class": "functional"}),
                         ("benchmarl config", "Experiment")):
        edited = tmp_path / "edited.pt"
        torch.save({**data, "model_config": {**data["model_config"], field: value}}, edited)
        with pytest.raises(ValueError, match=r"is not a BenchMARL policy file that loads"):
            load_policy(edited)
