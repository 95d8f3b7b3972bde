"""One observation layout (ObservationConfig.unified): a policy of it flies every shipped
scenario kind, and the shipped policies keep flying in their own recorded layouts."""

import dataclasses

import numpy as np
import pytest
import torch

import mjcorridor as mjc
from mjcorridor import shipped
from mjcorridor.batch import FLYING, CorridorBatch
from mjcorridor.config import EnvConfig, ObservationConfig, PhysicsConfig, TrafficConfig
from mjcorridor.evaluation import arrival, capacity
from mjcorridor.observations import layout, token_dim
from mjcorridor.policies import env_config_for
from mjcorridor.scenarios import SCENARIOS, scenario
from mjcorridor.transrl import TransRLNet, TransRLPolicy, load_policy
from mjcorridor.transrl.checkpoint import env_config_to_dict, make_checkpoint, save_checkpoint
from mjcorridor.transrl.model import ModelConfig

UNIFIED = ObservationConfig.unified()
TRAINED = EnvConfig(observation=UNIFIED)


@pytest.fixture(scope="module")
def policy():
    torch.manual_seed(0)
    net = TransRLNet(ModelConfig(token_dim=token_dim(UNIFIED))).eval()
    return TransRLPolicy(net, "cpu", layout(UNIFIED), TRAINED)


def fly_one_step(policy, route, config, test, num_uavs=3, mode="kinematic"):
    """One step of two worlds: the observation has the policy's shapes, the UAVs move."""
    batch = CorridorBatch(num_worlds=2, num_uavs=num_uavs, route=route, mode=mode,
                          config=env_config_for(policy, config), test=test, seed=0)
    obs, _ = batch.reset()
    assert obs["neighbors"].shape[2:] == (policy.layout["max_neighbors"],
                                          policy.net.config.token_dim)
    start = batch.positions.copy()
    actions = policy.act(obs)
    assert actions.shape == (2, num_uavs, 3) and np.isfinite(actions).all()
    batch.step(actions)
    return batch, start


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_a_unified_policy_flies_every_named_scenario(policy, name):
    preset = scenario(name)
    batch, start = fly_one_step(policy, preset.route, preset.config, preset.test)
    flying = batch.status == FLYING
    assert (np.linalg.norm(batch.positions - start, axis=-1)[flying] > 0).all()


@pytest.mark.parametrize("route, test", [("cttc", True), (3, False), (7, True), ("c", True)])
def test_a_unified_policy_flies_routes_in_both_route_modes(policy, route, test):
    fly_one_step(policy, route, EnvConfig(), test)


@pytest.mark.parametrize("traffic", [
    TrafficConfig(schedule="poisson", rate=0.5, continuous=True, horizon=50),
    TrafficConfig(schedule="waves", size=2, interval=5, continuous=True, horizon=50),
    TrafficConfig(schedule="waves", size=2, interval=5)])
def test_a_unified_policy_flies_every_traffic_schedule(policy, traffic):
    for name in ("paper", "htransrl-l21", "net-diamond"):
        preset = scenario(name)
        fly_one_step(policy, preset.route, dataclasses.replace(preset.config, traffic=traffic),
                     preset.test)


@pytest.mark.parametrize("physics", ["default", "quadrotor"])
def test_a_unified_policy_flies_both_bodies_in_physics_mode(policy, physics):
    config = dataclasses.replace(scenario("htransrl-l20").config,
                                 physics=PhysicsConfig.preset(physics))
    fly_one_step(policy, "cttc", config, True, num_uavs=2, mode="physics")


def test_no_figure_skips_a_unified_policy_for_its_layout(policy, tmp_path):
    path = save_checkpoint(tmp_path / "unified.pt", make_checkpoint(
        "policy", model=policy.net.state_dict(),
        model_config=dataclasses.asdict(policy.net.config),
        env_config=env_config_to_dict(TRAINED), layout=layout(UNIFIED), args={},
        counters={}))
    models = {"unified": str(path)}
    fit, notes = arrival.fitting_models(models, list(arrival.HTRANSRL_LEVELS.values()))
    assert fit == models and notes == []
    cells, notes = arrival.network_plan(models, 1, 0)
    assert notes == [] and {c.scenario for c in cells} == set(arrival.NETWORK_SCENARIOS)
    routes = ["cttc", "cttcttcttc", "htransrl-l21"]
    fit, notes = capacity.fitting([(str(path), r) for r in routes])
    assert [r for _, r in fit] == routes and notes == []
    result = mjc.evaluate(load_policy(path), scenario="paper", num_uavs=2, episodes=1,
                          num_worlds=1)
    assert result.episodes == 1


def test_the_shipped_policies_still_fly_in_their_own_layouts():
    layouts = shipped.layouts()
    assert {"transrl-4", "transrl-obstacles"} <= set(layouts)
    for name, recorded in layouts.items():
        old = load_policy(name)
        assert old.layout == recorded
        for config in (None, EnvConfig()):           # its own config, and the paper's
            flown = env_config_for(old, config)
            assert layout(flown.observation) == recorded
            batch = CorridorBatch(num_worlds=1, num_uavs=2, route="cttc", config=flown,
                                  test=True, seed=0)
            obs, _ = batch.reset()
            assert obs["neighbors"].shape[2] == recorded["max_neighbors"]
            batch.step(old.act(obs))
    # a 6-token policy without type flags is still refused where obstacles need them
    with pytest.raises(ValueError, match="max_neighbors=6, the env has 10"):
        env_config_for(load_policy("transrl-4"), scenario("htransrl-l21").config)
