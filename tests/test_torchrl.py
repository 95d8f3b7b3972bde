"""mjcorridor.torchrl: TorchRL specs in both modes, the same trajectories as CorridorBatch,
auto-reset the TorchRL way (the [torchrl] extra; CI installs it, so nothing skips there)."""

import os
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

if os.environ.get("CI"):
    import torch
else:
    torch = pytest.importorskip("torch")
    pytest.importorskip("torchrl")

from torchrl.collectors import Collector  # noqa: E402  (SyncDataCollector before 0.15)
from torchrl.envs.utils import check_env_specs  # noqa: E402

import mjcorridor as mjc  # noqa: E402
from mjcorridor.batch import FLYING, TIMEOUT, WAITING, CorridorBatch  # noqa: E402
from mjcorridor.torchrl import (  # noqa: E402
    GROUP,
    CorridorTorchRLEnv,
    flat_dim,
    flat_observation,
)


def obs_of(td, next_: bool = False) -> dict[str, np.ndarray]:
    """The CorridorBatch-style observation dict held by a TorchRL tensordict."""
    root = td["next"] if next_ else td
    return {"self": root[GROUP, "self"].numpy(), "neighbors": root[GROUP, "neighbors"].numpy(),
            "mask": root[GROUP, "mask"].numpy().astype(np.int8)}


def assert_same_obs(td_obs: dict, td_flat, batch_obs: dict) -> None:
    for key in ("self", "neighbors", "mask"):
        np.testing.assert_array_equal(td_obs[key], batch_obs[key], err_msg=key)
    np.testing.assert_array_equal(td_flat, flat_observation(batch_obs))


@pytest.mark.parametrize("mode", ["kinematic", "physics"])
@pytest.mark.parametrize("num_uavs", [1, 7])
def test_check_env_specs(mode, num_uavs):
    env = CorridorTorchRLEnv(3, num_uavs, route=4, mode=mode, seed=0)
    check_env_specs(env, seed=1)
    assert env.batch_size == torch.Size([3])
    spec = env.full_observation_spec[GROUP]
    assert spec["observation"].shape == (3, num_uavs, flat_dim(env.config))
    assert spec["mask"].dtype == torch.bool
    assert env.full_action_spec[GROUP, "action"].shape == (3, num_uavs, 3)
    assert set(env.done_keys) == {"done", "terminated", "truncated", (GROUP, "done"),
                                  (GROUP, "terminated"), (GROUP, "truncated")}


def test_check_env_specs_with_obstacle_tokens():
    env = CorridorTorchRLEnv(2, 4, scenario="htransrl-train", seed=0)
    check_env_specs(env, seed=0)
    assert env.full_observation_spec[GROUP, "neighbors"].shape == (2, 4, 10, 10)


def scripted_step(env, td, policy):
    """Act with the scripted policy on what the env observes (float32 actions)."""
    actions = policy.act(obs_of(td)).astype(np.float32)
    td[GROUP, "action"] = torch.from_numpy(actions)
    return actions.astype(np.float64)


@pytest.mark.parametrize("mode,num_worlds,num_uavs", [("kinematic", 4, 5), ("physics", 2, 3)])
def test_a_whole_episode_equals_corridor_batch(mode, num_worlds, num_uavs):
    env = CorridorTorchRLEnv(num_worlds, num_uavs, route="cttc", mode=mode, test=True)
    ref = CorridorBatch(num_worlds, num_uavs, "cttc", mode, test=True)
    policy = mjc.ScriptedPolicy(env.config)
    td = env.reset(seed=7)
    obs, _ = ref.reset(7)
    assert_same_obs(obs_of(td), td[GROUP, "observation"].numpy(), obs)
    ended = np.zeros((num_worlds, num_uavs), dtype=bool)
    timed_out = np.zeros_like(ended)
    steps = 0
    while (ref.status == FLYING).any():
        actions = scripted_step(env, td, policy)
        td = env.step(td)
        obs, rewards, term, trunc, info = ref.step(actions)
        steps += 1
        assert_same_obs(obs_of(td, next_=True), td["next", GROUP, "observation"].numpy(), obs)
        np.testing.assert_array_equal(td["next", GROUP, "reward"][..., 0].numpy(),
                                      rewards.astype(np.float32))
        ended |= term | trunc
        timed_out |= trunc
        np.testing.assert_array_equal(td["next", GROUP, "done"][..., 0].numpy(), ended)
        np.testing.assert_array_equal(td["next", GROUP, "terminated"][..., 0].numpy(),
                                      ended & ~timed_out)
        np.testing.assert_array_equal(td["next", GROUP, "truncated"][..., 0].numpy(), timed_out)
        # this step's events are the newly set flags, as CorridorBatch reports them
        newly = td["next", GROUP, "terminated"] & ~td[GROUP, "terminated"]
        np.testing.assert_array_equal(newly[..., 0].numpy(), term)
        np.testing.assert_array_equal(td["next", GROUP, "info", "status"].numpy(), ref.status)
        world_done = ~(ref.status == FLYING).any(axis=1)
        np.testing.assert_array_equal(td["next", "done"][:, 0].numpy(), world_done)
        np.testing.assert_array_equal(td["next", "truncated"][:, 0].numpy(),
                                      world_done & (ref.status == TIMEOUT).any(axis=1))
        td = td["next"].clone().update({GROUP: td["next", GROUP].exclude("reward")})
    assert steps > 20
    assert td["done"].all()


def test_auto_reset_puts_the_final_observation_in_next_and_resets_done_worlds():
    b, n = 6, 3
    env = CorridorTorchRLEnv(b, n, route=2, seed=11)
    ref = CorridorBatch(b, n, 2, seed=11, auto_reset=True)
    policy = mjc.ScriptedPolicy(env.config)

    def act(td):
        td[GROUP, "action"] = torch.from_numpy(policy.act(obs_of(td)).astype(np.float32))
        return td

    rollout = env.rollout(300, act, break_when_any_done=False)
    obs, _ = ref.reset(11)
    resets = 0
    for t in range(rollout.shape[1]):
        td = rollout[:, t]
        assert_same_obs(obs_of(td), td[GROUP, "observation"].numpy(), obs)
        assert not td["done"].any()                      # every step starts from a live world
        obs, rewards, _, _, info = ref.step(td[GROUP, "action"].numpy().astype(np.float64))
        np.testing.assert_array_equal(td["next", GROUP, "reward"][..., 0].numpy(),
                                      rewards.astype(np.float32))
        done = info["done_worlds"]
        np.testing.assert_array_equal(td["next", "done"][:, 0].numpy(), done)
        nxt = obs_of(td, next_=True)
        if done.any():
            resets += int(done.sum())
            final = info["final_observation"]
            worlds = np.flatnonzero(done)
            for key in final:       # the last observation of an ended world is in "next"
                np.testing.assert_array_equal(nxt[key][worlds], final[key], err_msg=key)
            np.testing.assert_array_equal(
                td["next", GROUP, "info", "status"].numpy()[worlds], info["final_status"])
            assert td["next", GROUP, "done"][worlds].all()
        live = ~done
        for key in nxt:
            np.testing.assert_array_equal(nxt[key][live], obs[key][live], err_msg=key)
    assert resets >= 3
    # after the last step TorchRL resets the done worlds: the env now is the batch's state
    np.testing.assert_array_equal(env.batch.positions, ref.positions)
    np.testing.assert_array_equal(env.batch.status, ref.status)


def test_a_reset_mask_resets_only_those_worlds():
    env = CorridorTorchRLEnv(3, 2, route=3, seed=0)
    td = env.reset()
    for _ in range(5):
        td["agents", "action"] = torch.full((3, 2, 3), 0.5)
        td = env.step(td)["next"].exclude(("agents", "reward"))
    before = env.batch.positions.copy()
    steps = env.batch.steps.copy()
    mask = torch.tensor([[False], [True], [False]])
    out = env.reset(td.clone().set("_reset", mask))
    np.testing.assert_array_equal(env.batch.positions[[0, 2]], before[[0, 2]])
    assert env.batch.steps.tolist() == [steps[0], 0, steps[2]]
    np.testing.assert_array_equal(out[GROUP, "self"].numpy(), env.batch.observation()["self"])


def test_seeding_matches_corridor_batch():
    env = CorridorTorchRLEnv(4, 3, route=4)
    ref = CorridorBatch(4, 3, 4)
    expected, _ = ref.reset(123)
    env.set_seed(123)
    np.testing.assert_array_equal(env.reset()[GROUP, "self"].numpy(), expected["self"])
    np.testing.assert_array_equal(env.reset(seed=123)[GROUP, "self"].numpy(), expected["self"])
    built = CorridorTorchRLEnv(4, 3, route=4, seed=123)
    np.testing.assert_array_equal(built.reset()[GROUP, "self"].numpy(), expected["self"])


def test_actions_outside_the_box_are_refused_or_clamped():
    env = CorridorTorchRLEnv(1, 2, route="c", seed=0)
    td = env.reset()
    td[GROUP, "action"] = torch.full((1, 2, 3), 1.5)
    with pytest.raises(ValueError, match="outside"):
        env.step(td)
    clamped = CorridorTorchRLEnv(1, 2, route="c", seed=0, clamp_actions=True)
    td = clamped.reset()
    td[GROUP, "action"] = torch.full((1, 2, 3), 1.5)
    assert clamped.step(td)["next", GROUP, "reward"].shape == (1, 2, 1)


@pytest.mark.parametrize("kwargs, kind, message", [
    (dict(device="xyz"), ValueError, "device must be a torch.device or a device name"),
    (dict(clamp_actions="yes"), TypeError, "clamp_actions must be True or False, got 'yes'"),
])
def test_bad_construction_arguments_are_one_line_errors(kwargs, kind, message):
    with pytest.raises(kind, match=message) as err:
        CorridorTorchRLEnv(1, 2, route="c", **kwargs)
    assert "\n" not in str(err.value)


def test_bad_seeds_reset_masks_and_missing_actions_are_one_line_errors_changing_nothing():
    env = CorridorTorchRLEnv(2, 2, route="c", seed=0)
    td = env.reset()
    td[GROUP, "action"] = torch.full((2, 2, 3), 0.5)
    td = env.step(td)["next"].exclude((GROUP, "reward"))
    before = (env.batch.positions.copy(), env.batch.steps.copy(),
              env.batch.rng.bit_generator.state)
    calls = [
        (lambda: env.set_seed("a"), "CorridorTorchRLEnv.set_seed: seed must be a non-negative"),
        (lambda: env.reset(seed=1.5), "CorridorTorchRLEnv.reset: seed must be a non-negative"),
        (lambda: env.reset(td.clone().set("_reset", torch.ones(2, 3, dtype=torch.bool))),
         r"_reset must have shape \(2, 1\), one flag per world, got \(2, 3\)"),
        (lambda: env.step(td.clone()), r"the tensordict has no \('agents', 'action'\)"),
    ]
    for call, message in calls:
        with pytest.raises(ValueError, match=message) as err:
            call()
        assert "\n" not in str(err.value)
        np.testing.assert_array_equal(env.batch.positions, before[0])
        np.testing.assert_array_equal(env.batch.steps, before[1])
        assert env.batch.rng.bit_generator.state == before[2]


def test_device_argument_places_the_tensors():
    env = CorridorTorchRLEnv(2, 2, route="c", seed=0, device="cpu")
    td = env.rand_step(env.reset())
    assert env.device == torch.device("cpu")
    assert td["next", GROUP, "observation"].device == torch.device("cpu")


SCHEDULES = {
    "together": mjc.TrafficConfig(),
    "waves": mjc.TrafficConfig(schedule="waves", size=1, interval=4),
    "poisson": mjc.TrafficConfig(schedule="poisson", rate=0.3),
    "continuous": mjc.TrafficConfig(schedule="poisson", rate=0.3, continuous=True, horizon=40),
}


def schedule_config(name: str) -> mjc.EnvConfig:
    """Short episodes (t_max 60) under one of the departure schedules of SCHEDULES."""
    config = mjc.EnvConfig()
    return replace(config, limits=replace(config.limits, t_max=60), traffic=SCHEDULES[name])


def assert_waiting_uavs_are_not_done(td, continuous: bool) -> None:
    """A waiting UAV is alive but inactive: neither it nor its world is done (under continuous
    flow a slot waits for its next flight in the step its last one ended, flagged done)."""
    status = td[GROUP, "info", "status"]
    waiting = status == WAITING
    assert continuous or not td[GROUP, "done"][..., 0][waiting].any()
    assert not td["done"][..., 0][waiting.any(-1)].any()
    live = ((status == FLYING) | waiting).any(-1)
    np.testing.assert_array_equal(td["done"][..., 0].numpy(), ~live.numpy())


@pytest.mark.parametrize("schedule", sorted(SCHEDULES))
def test_check_env_specs_and_a_collector_pass_with_every_schedule(schedule):
    env = CorridorTorchRLEnv(3, 4, route="c", config=schedule_config(schedule), seed=0)
    check_env_specs(env, seed=0)
    first = env.reset(seed=1)
    assert not first["done"].any() and not first[GROUP, "done"].any()
    if schedule != "together":
        assert (first[GROUP, "info", "status"] == WAITING).any()
    collector = Collector(env, None, frames_per_batch=3 * 70, total_frames=3 * 140)
    worlds_done = 0
    for data in collector:
        assert not data["done"].any()                 # every step starts in a live world
        assert_waiting_uavs_are_not_done(data["next"], env.config.traffic.continuous)
        worlds_done += int(data["next", "done"].sum())
    collector.shutdown()
    assert worlds_done >= 3


@pytest.mark.parametrize("schedule", sorted(SCHEDULES))
def test_trajectories_equal_corridor_batch_under_every_schedule(schedule):
    """Same seed and actions: TorchRL's auto-reset gives CorridorBatch(auto_reset=True)'s
    observations, rewards, statuses and done worlds, and the UAV flags are the batch's
    terminations and truncations (per flight under continuous flow, else until the reset)."""
    b, n = 3, 4
    config = schedule_config(schedule)
    env = CorridorTorchRLEnv(b, n, route="c", config=config, seed=5)
    ref = CorridorBatch(b, n, "c", config=config, seed=5, auto_reset=True)
    policy = mjc.ScriptedPolicy(config)

    def act(td):
        td[GROUP, "action"] = torch.from_numpy(policy.act(obs_of(td)).astype(np.float32))
        return td

    rollout = env.rollout(150, act, break_when_any_done=False)
    obs, _ = ref.reset(5)
    term_so_far = np.zeros((b, n), dtype=bool)
    trunc_so_far = np.zeros((b, n), dtype=bool)
    ended_with_others_waiting = resets = 0
    for t in range(rollout.shape[1]):
        td = rollout[:, t]
        assert_same_obs(obs_of(td), td[GROUP, "observation"].numpy(), obs)
        obs, rewards, term, trunc, info = ref.step(td[GROUP, "action"].numpy().astype(np.float64))
        np.testing.assert_array_equal(td["next", GROUP, "reward"][..., 0].numpy(),
                                      rewards.astype(np.float32))
        done = info["done_worlds"]
        np.testing.assert_array_equal(td["next", "done"][:, 0].numpy(), done)
        if not config.traffic.continuous:
            term, trunc = term_so_far | term, trunc_so_far | trunc
        np.testing.assert_array_equal(td["next", GROUP, "terminated"][..., 0].numpy(), term)
        np.testing.assert_array_equal(td["next", GROUP, "truncated"][..., 0].numpy(), trunc)
        status = info["status"]
        np.testing.assert_array_equal(td["next", GROUP, "info", "status"].numpy(), status)
        ended_with_others_waiting += int(((term | trunc).any(1)
                                          & (status == WAITING).any(1) & ~done).sum())
        resets += int(done.sum())
        term_so_far, trunc_so_far = term & ~done[:, None], trunc & ~done[:, None]
    assert resets >= 2
    if schedule != "together":
        assert ended_with_others_waiting > 0       # a world goes on while its UAVs wait


def test_mjcorridor_does_not_import_torchrl():
    code = "import sys, mjcorridor, mjcorridor.evaluate; print('torchrl' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"


def test_the_safety_filter_flies_inside_step_and_its_interventions_are_in_info():
    """config.safety reaches the batch: the filtered trajectory equals CorridorBatch's with
    the same config, and ("agents", "info", "safety_*") hold its info["safety"]."""
    config = replace(mjc.scenario("htransrl-l20").config, safety=mjc.SafetyConfig(mode="cbf"))
    env = CorridorTorchRLEnv(2, 4, route="cttc", config=config, seed=0)
    check_env_specs(env, seed=3)
    batch = CorridorBatch(2, 4, "cttc", config=config)
    policy = mjc.ScriptedPolicy(config)
    td = env.reset(seed=3)
    batch_obs, _ = batch.reset(3)
    assert not td[GROUP, "info", "safety_changed"].any()
    changed = 0
    for _ in range(12):
        actions = scripted_step(env, td, policy)
        td = env.step(td)
        batch_obs, *_, info = batch.step(actions)
        for k in ("changed", "infeasible", "recovering"):
            np.testing.assert_array_equal(td["next", GROUP, "info", f"safety_{k}"].numpy(),
                                          info["safety"][k])
        np.testing.assert_allclose(td["next", GROUP, "info", "safety_correction"].numpy(),
                                   info["safety"]["correction"], rtol=1e-6)
        changed += int(info["safety"]["changed"].sum())
        td = td["next"]
    assert changed > 0
    np.testing.assert_array_equal(td[GROUP, "self"].numpy(), batch_obs["self"].astype(np.float32))
    plain = CorridorTorchRLEnv(1, 2, route="cttc", seed=0)
    assert "safety_changed" not in plain.full_observation_spec[GROUP, "info"].keys()
