"""mjcorridor clone, the scripted controller cloned on the mixture (TransRL-G's warm start):
the mode's acceleration is the env's, every visited observation is labelled with the
scripted action, an expert share of 1 flies the scripted controller exactly, fitting lowers
the loss, the file it writes loads as a policy and starts a mixture run, bad input is one
line."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from mjcorridor.kinematics import action_to_acceleration
from mjcorridor.observations import layout
from mjcorridor.policies import ScriptedPolicy
from mjcorridor.training import clone
from mjcorridor.training.clone import CloneConfig, Cloner, Dataset, mode_acceleration
from mjcorridor.training.mixture import MixtureBatch, MixtureConfig, mixture_env_config
from mjcorridor.training.options import Args, check_args
from mjcorridor.training.transrl import main as train
from mjcorridor.transrl.checkpoint import load_checkpoint, load_policy
from mjcorridor.transrl.model import beta_mode

MIX = MixtureConfig(groups=2, redraw_every=2, horizon=20, validation_cells=2)
TINY = CloneConfig(rounds=2, steps=6, worlds=4, epochs=1, minibatch_size=256,
                   validate_episodes=2, seed=5)


def test_the_mode_acceleration_is_the_env_acceleration_of_the_beta_mode():
    gen = torch.Generator().manual_seed(0)
    alpha, beta = 1.0 + 30 * torch.rand(500, 3, generator=gen), 1.0 + 30 * torch.rand(
        500, 3, generator=gen)
    got = mode_acceleration(alpha, beta, 0.3).numpy()
    want = action_to_acceleration(beta_mode(alpha, beta).double().numpy(), 0.3)
    np.testing.assert_allclose(got, want, atol=1e-6)
    assert np.all(np.linalg.norm(got, axis=-1) <= 0.3 + 1e-6)


def test_the_dataset_keeps_the_newest_rows_with_tokens_padded_to_the_widest():
    def part(rows, width, value):
        return {"own": np.full((rows, 2), value, np.float32),
                "tokens": np.full((rows, width, 3), value, np.float32),
                "mask": np.ones((rows, width), bool), "accel": np.zeros((rows, 3)),
                "ret": np.full(rows, value)}

    data = Dataset(5)
    for value, (rows, width) in enumerate([(3, 2), (4, 1), (2, 4)]):
        data.add(part(rows, width, value))
    out = data.arrays()
    assert len(out["own"]) == 5 and out["tokens"].shape == (5, 4, 3)
    assert out["ret"].tolist() == [1, 1, 1, 2, 2]                    # the newest five
    assert out["mask"][:3, 1:].sum() == 0 and out["mask"][3:].all()  # padding is masked


def test_an_expert_share_of_one_flies_the_scripted_controller_and_labels_each_observation():
    cloner = Cloner(TINY, MIX)
    base = dataclasses.replace(mixture_env_config(), backend=TINY.backend)
    twin = MixtureBatch(MIX, TINY.worlds, TINY.seed, base, TINY.zeta)
    twin_obs = twin.reset()[0]
    twin.begin_rollout()
    expert = ScriptedPolicy(mixture_env_config())
    seen, active = [], []
    for _ in range(TINY.steps):
        seen.append(twin_obs)
        twin_obs, *_, info = twin.step(expert.act(twin_obs))
        active.append(info["active"])
    data = cloner.fly(1.0)
    for key, value in twin_obs.items():
        np.testing.assert_array_equal(cloner.obs[key], value)       # the same trajectory
    flown = np.concatenate([o["self"][a] for o, a in zip(seen, active, strict=True)])
    assert len(flown) > 0 and len(data["ret"]) == len(data["accel"]) == len(flown)
    np.testing.assert_array_equal(data["own"], flown.astype(np.float32))
    labels = expert.act({k: v[None] for k, v in
                         {"self": data["own"], "neighbors": data["tokens"],
                          "mask": data["mask"]}.items()})[0]
    np.testing.assert_allclose(data["accel"], action_to_acceleration(labels, 0.3), atol=1e-4)


def test_fitting_lowers_the_action_loss_on_a_fixed_dataset():
    cloner = Cloner(TINY, MIX)
    cloner.data.add(cloner.fly(1.0))
    first = cloner.fit()
    for _ in range(5):
        last = cloner.fit()
    assert last["action_loss"] < 0.7 * first["action_loss"]
    assert last["concentration_loss"] < first["concentration_loss"]


def test_the_clone_is_a_policy_that_loads_and_starts_a_mixture_run(tmp_path):
    out = tmp_path / "clone.pt"
    result = clone.run(TINY, out, progress=False, mix=MIX)
    rows = (tmp_path / "clone.csv").read_text().splitlines()
    assert rows[0].split(",") == list(clone.LOG_FIELDS) and len(rows) == 1 + TINY.rounds
    assert 0.0 <= result["best_validation"] <= 1.0
    policy = load_policy(out, mixture_env_config())
    assert policy.layout == layout(mixture_env_config().observation)
    start = load_checkpoint(out)["model"]
    args = Args(mixture=True, mixture_groups=2, mixture_redraw=2, num_worlds=4,
                rollout_steps=4, epochs=1, minibatch_size=256, total_steps=16, lr=1e-12,
                out=str(tmp_path / "run"), checkpoint_every=0, progress=False,
                tensorboard=False, sync=True, validate_every=0, init_policy=str(out))
    check_args(args)
    trained = load_checkpoint(train(args)["checkpoint"])["model"]
    for name, tensor in start.items():           # one update at lr 1e-12: the clone's weights
        torch.testing.assert_close(trained[name], tensor, atol=1e-8, rtol=0), name


@pytest.mark.parametrize("argv, message", [
    (["--rounds", "0"], "--rounds must be >= 1, got 0"),
    (["--zeta", "1.5"], r"--zeta must be in \[0, 1\], got 1.5"),
    (["--worlds", "3"], "--worlds must be >= the mixture's 8 groups, got 3"),
    (["--concentration", "0"], "--concentration must be a finite number > 0, got 0.0"),
])
def test_bad_options_are_refused_in_one_line(tmp_path, argv, message):
    with pytest.raises(ValueError, match=message) as err:
        clone.main(["--out", str(tmp_path / "c.pt"), *argv])
    assert "\n" not in str(err.value) and not (tmp_path / "c.pt").exists()


def test_an_existing_out_is_kept_unless_overwrite(tmp_path):
    out = tmp_path / "c.pt"
    out.write_bytes(b"mine")
    with pytest.raises(ValueError, match="exists: choose another path or pass --overwrite"):
        clone.main(["--out", str(out)])
    assert out.read_bytes() == b"mine"
