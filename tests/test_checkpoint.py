"""Checkpoints: weights-only files, versioned, one clear line for anything that is not one."""

import copy
import dataclasses
import hashlib
import io
import pickle
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch

from mjcorridor.config import EnvConfig, PhysicsConfig
from mjcorridor.training.options import Args
from mjcorridor.training.transrl import main
from mjcorridor.transrl import NotACheckpoint, export_policy, load_checkpoint, load_policy
from mjcorridor.transrl.checkpoint import (
    FORMAT,
    VERSION,
    env_config_from_dict,
    env_config_to_dict,
    save_checkpoint,
)
from mjcorridor.transrl.model import obs_to_tensors, sample_actions

ROOT = Path(__file__).parents[1]
SHIPPED = [ROOT / "assets" / "policies" / f"transrl-{n}.pt" for n in range(1, 5)]


def weights_digest(model: dict[str, torch.Tensor]) -> str:
    """sha256 over a state dict's names and tensor bytes: stored numbers, the same on every
    machine."""
    h = hashlib.sha256()
    for name in sorted(model):
        h.update(name.encode())
        h.update(model[name].contiguous().numpy().tobytes())
    return h.hexdigest()


def float32_error(policy, obs: dict[str, np.ndarray]) -> tuple[np.ndarray, float]:
    """The policy's float32 actions and their largest distance from the same network's
    actions in float64 (the exact result, up to 1e-16): how far float32 rounding moves them
    on this machine."""
    actions = policy.act(obs, deterministic=True)
    (own, tokens, mask), lead = obs_to_tensors(obs)
    with torch.no_grad():
        exact = sample_actions(copy.deepcopy(policy.net).double(), own.double(),
                               tokens.double(), mask, True)[0].numpy().reshape(*lead, 3)
    return actions, float(np.abs(actions - exact).max())


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_shipped_policy_loads_weights_only_and_acts_as_before_the_resave(n):
    """tests/data/shipped_actions.npz holds a fixed batch of observations, the actions each
    shipped policy gave on it before the files were re-saved as policy-only files (float32,
    on the development machine), and a digest of the weights of the re-saved files.

    The weights must be equal bit for bit. The actions are float32 arithmetic on another
    machine's CPU: each machine's result lies within its float32 error E of the exact one,
    so two machines agree within 2E; with E measured here and a factor 2 for the other
    machine's rounding, within 4E (4e-6 to 6e-4 for these four networks)."""
    raw = torch.load(SHIPPED[n - 1], map_location="cpu", weights_only=True)
    assert (raw["format"], raw["version"], raw["kind"]) == (FORMAT, VERSION, "policy")
    assert not {"optimizer", "rng", "env", "env_state", "curriculum"} & set(raw)
    data = np.load(ROOT / "tests" / "data" / "shipped_actions.npz")
    assert weights_digest(raw["model"]) == str(data[f"weights_{n}"])
    obs = {k.removeprefix("obs_"): data[k] for k in data if k.startswith("obs_")}
    assert obs["mask"].sum() > 0            # neighbours are seen: the encoder is exercised
    actions, error = float32_error(load_policy(SHIPPED[n - 1]), obs)
    assert 0 < error < 1e-3                 # float32 rounding, not a different network
    np.testing.assert_allclose(actions, data[f"actions_{n}"], rtol=0, atol=4 * error)


class Intruder:
    """Any class: pickling it stores code to be imported and called on load."""


def _refused(path: Path, why: str) -> None:
    with pytest.raises(NotACheckpoint) as err:
        load_policy(path)
    message = str(err.value)
    assert message.startswith(f"{path} is not a mjcorridor checkpoint (") and why in message
    assert "\n" not in message
    assert not any(theirs in message for theirs in ("weights_only", "PytorchStreamReader",
                                                    "Unpickl", "zip archive", "load key"))


def test_files_that_are_not_checkpoints_get_one_clear_line(tmp_path):
    random_bytes = tmp_path / "random.pt"
    random_bytes.write_bytes(np.random.default_rng(0).bytes(5000))
    _refused(random_bytes, "not a torch file")
    short = tmp_path / "junk.pt"                   # too short for torch's legacy header
    short.write_bytes(b"junk")
    _refused(short, "not a torch file")
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(SHIPPED[0].read_bytes()[:1000])
    _refused(truncated, "truncated")
    other = tmp_path / "other.pt"                  # another program's torch file
    torch.save({"state_dict": {"w": torch.zeros(3)}, "epoch": 3}, other)
    _refused(other, "no mjcorridor format marker")
    archive = tmp_path / "archive.pt"
    with zipfile.ZipFile(archive, "w") as z:
        z.writestr("hello.txt", "not a checkpoint")
    _refused(archive, "not a torch file")
    future = tmp_path / "future.pt"
    ckpt = torch.load(SHIPPED[0], weights_only=True)
    torch.save({**ckpt, "version": VERSION + 1}, future)
    _refused(future, f"format version {VERSION + 1}")
    tensor = tmp_path / "tensor.pt"
    torch.save(torch.zeros(2), tensor)
    _refused(tensor, "holds a Tensor")


def test_a_checkpoint_with_a_pickled_object_inside_is_refused(tmp_path):
    ckpt = torch.load(SHIPPED[0], weights_only=True)
    path = tmp_path / "intruder.pt"
    buf = io.BytesIO()
    torch.save({**ckpt, "args": Intruder()}, buf)
    path.write_bytes(buf.getvalue())
    _refused(path, "pickled Python objects")


def test_the_refusal_crosses_a_process_pool_whole():
    """Sweeps load policies in worker processes: the error must unpickle as itself."""
    err = pickle.loads(pickle.dumps(NotACheckpoint("x.pt", "not a torch file")))
    assert type(err) is NotACheckpoint
    assert str(err) == "x.pt is not a mjcorridor checkpoint (not a torch file)"


def test_missing_file_is_named(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        load_checkpoint(tmp_path / "nope.pt")
    with pytest.raises(ValueError, match="is a directory, not a file"):
        load_checkpoint(tmp_path)


def test_env_config_round_trips_and_fills_fields_added_later():
    config = EnvConfig(physics=PhysicsConfig.realistic())
    data = env_config_to_dict(config)
    assert env_config_from_dict(data) == config
    data["physics"].pop("lag")               # as if written before the field existed
    del data["spawn"]
    restored = env_config_from_dict(data)
    assert restored.physics.lag == PhysicsConfig().lag and restored.spawn == EnvConfig().spawn
    with pytest.raises(ValueError, match="unknown field 'warp'"):
        env_config_from_dict({**data, "limits": {"warp": 9}})
    with pytest.raises(ValueError, match="unknown section 'gravity'"):
        env_config_from_dict({**data, "gravity": {}})


@pytest.mark.slow
def test_training_checkpoint_resumes_and_exports_a_policy_that_cannot_resume(tmp_path):
    args = Args(corridors=1, num_worlds=4, num_uavs=3, rollout_steps=8, epochs=1,
                minibatch_size=32, total_steps=64, out=str(tmp_path / "run"),
                checkpoint_every=0, validate_every=0, progress=False, tensorboard=False)
    result = main(args)
    training = torch.load(result["checkpoint"], weights_only=True)
    env = training["env"]  # the episodes of all 4 worlds, split as they were flown
    halves = [env["batch"], env["partner"]["env"]["batch"]] if "partner" in env else [
        env["batch"]]
    assert training["kind"] == "training"
    assert sum(h["positions"].shape[0] for h in halves) == 4
    assert all(h["positions"].shape[1:] == (3, 3) for h in halves)
    policy_file = export_policy(result["checkpoint"], tmp_path / "policy.pt")
    policy = torch.load(policy_file, weights_only=True)
    assert policy["kind"] == "policy" and "optimizer" not in policy
    for name, tensor in training["model"].items():
        assert torch.equal(tensor, policy["model"][name]), name
    with pytest.raises(ValueError, match="policy checkpoint: it holds no training state"):
        main(dataclasses.replace(args, resume=str(policy_file)))
    resumed = main(dataclasses.replace(args, resume=result["checkpoint"], total_steps=96,
                                       out=str(tmp_path / "resumed")))
    assert resumed["global_step"] == 96


def test_checkpoints_are_written_atomically(tmp_path):
    path = tmp_path / "a" / "ckpt.pt"
    save_checkpoint(path, {"x": torch.ones(2)})
    assert [p.name for p in path.parent.iterdir()] == ["ckpt.pt"]
