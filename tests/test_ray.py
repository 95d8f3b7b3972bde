"""Scaling out: sweeps on a local Ray cluster match the local path byte for byte, failed and
dying tasks are reported or retried without losing the other cells, and a checkpoint saved
from a GPU run loads on a CPU-only machine and acts the same."""

import dataclasses
import os
import sys

import numpy as np
import pytest
import torch

ray = pytest.importorskip("ray", reason="needs the [distributed] extra")

from mjcorridor.config import EnvConfig  # noqa: E402
from mjcorridor.evaluation import arrival, ray_backend  # noqa: E402
from mjcorridor.evaluation.ray_backend import LOCAL, TASK_OPTIONS, cluster, gather  # noqa: E402
from mjcorridor.training.transrl import Args, Trainer, main  # noqa: E402
from mjcorridor.transrl import TransRLPolicy, load_checkpoint, load_policy  # noqa: E402
from mjcorridor.transrl.checkpoint import save_checkpoint  # noqa: E402

pytestmark = pytest.mark.ray


@pytest.fixture(scope="module", autouse=True)
def local_cluster():
    """One local cluster of 2 CPUs for the module; the code under test reuses it."""
    with cluster(LOCAL, 2):
        yield


def sweep(out, *extra):
    return arrival.main(["--figures", "5", "--episodes", "3", "--models", "scripted",
                         "--workers", "1", "--out", str(out), *extra])


def test_ray_sweep_writes_the_same_files_as_local_processes(tmp_path):
    sweep(tmp_path / "local")
    sweep(tmp_path / "ray", "--ray")
    local, remote = tmp_path / "local", tmp_path / "ray"
    names = sorted(p.relative_to(local) for p in local.rglob("*") if p.is_file())
    assert len(names) == 4 + 3  # four cells; fig5 .csv, .md, .png
    assert names == sorted(p.relative_to(remote) for p in remote.rglob("*") if p.is_file())
    for name in names:
        assert (local / name).read_bytes() == (remote / name).read_bytes(), name


def test_failed_cells_are_named_and_the_others_kept(tmp_path):
    policies = tmp_path / "policies"
    policies.mkdir()
    (policies / "transrl-1.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(SystemExit) as exit_info:
        sweep(tmp_path / "out", "--models", "scripted", "TransRL-1", "--policies",
              str(policies), "--ray")
    message = exit_info.value.code
    assert isinstance(message, str) and "\n" not in message  # exit status 1, one line
    failed = [f"fig5_TransRL-1_{n}_n5_e3_s0" for n in (1, 2, 3, 4)]
    assert message.startswith("error: 4 of 8 cells failed: " + ", ".join(failed) + " (")
    kept = sorted(p.stem for p in (tmp_path / "out" / "cells").glob("*.json"))
    assert kept == [f"fig5_scripted_{n}_n5_e3_s0" for n in (1, 2, 3, 4)]
    assert not list((tmp_path / "out" / "cells").glob("*.tmp"))
    csv_lines = (tmp_path / "out" / "fig5.csv").read_text().splitlines()
    assert len(csv_lines) == 1 + 4 and all(",scripted," in line for line in csv_lines[1:])


def die_once(marker: str) -> int:
    """Kill the worker process the first time (no Python exception: a crash), then succeed."""
    if not os.path.exists(marker):
        open(marker, "w").close()
        os._exit(1)
    return os.getpid()


def test_a_task_whose_worker_dies_is_retried(tmp_path):
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    task = ray.remote(**TASK_OPTIONS)(die_once)
    results = {}
    failed = gather({task.remote(str(tmp_path / "marker")): "cell"}, results.__setitem__,
                    "tasks", "task")
    assert failed == {} and results["cell"] != os.getpid()


class OnGPU(torch.Tensor):
    """Stands in for a tensor of a CUDA run on a machine without a GPU: it says it lives on
    cuda:0, and .cpu() gives a plain CPU tensor back, as a real CUDA tensor does."""

    @property
    def device(self) -> torch.device:
        return torch.device("cuda", 0)

    @property
    def is_cuda(self) -> bool:
        return True

    def cpu(self, *args, **kwargs) -> torch.Tensor:
        return self.as_subclass(torch.Tensor).clone()


def on_gpu(obj):
    if isinstance(obj, torch.Tensor):
        return obj.detach().as_subclass(OnGPU)
    if isinstance(obj, dict):
        return {k: on_gpu(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return type(obj)(on_gpu(v) for v in obj)
    return obj


def test_checkpoint_of_a_cuda_run_loads_on_cpu_and_acts_the_same(tmp_path, monkeypatch):
    args = Args(corridors=2, num_worlds=4, num_uavs=3, rollout_steps=16, epochs=1,
                minibatch_size=64, total_steps=64, out=str(tmp_path / "run"),
                checkpoint_every=0, progress=False, tensorboard=False, seed=5)
    trainer = Trainer(args, EnvConfig())
    own, tokens, mask = (torch.as_tensor(trainer.obs[k]).flatten(0, 1)
                         for k in ("self", "neighbors", "mask"))
    sum(x.sum() for x in trainer.net(own, tokens, mask.bool())).backward()
    trainer.opt.step()  # Adam now holds per-parameter state tensors too
    with torch.no_grad():
        trainer.net.beta_head.weight.normal_(0.0, 0.5)  # a policy far from uniform
    expected = TransRLPolicy(trainer.net).act(trainer.obs)
    assert expected.std() > 0.05

    # the GPU run: tensors, optimiser state and recorded device all say cuda
    trainer.args = dataclasses.replace(args, device="cuda")
    net_state, opt_state = trainer.net.state_dict, trainer.opt.state_dict
    monkeypatch.setattr(trainer.net, "state_dict", lambda: on_gpu(net_state()))
    monkeypatch.setattr(trainer.opt, "state_dict", lambda: on_gpu(opt_state()))
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "get_rng_state_all",  # CPU byte tensors, as CUDA gives
                        lambda: [torch.zeros(16, dtype=torch.uint8)])
    assert trainer.net.state_dict()["beta_head.weight"].is_cuda
    path = save_checkpoint(tmp_path / "gpu.pt", trainer.checkpoint())
    monkeypatch.undo()

    ckpt = torch.load(path, map_location="cpu", weights_only=True)  # refuses OnGPU objects
    tensors = [v for v in ckpt["model"].values()] + [
        v for s in ckpt["optimizer"]["state"].values() for v in s.values()
        if isinstance(v, torch.Tensor)]
    assert len(ckpt["optimizer"]["state"]) == len(list(trainer.net.parameters()))
    assert all(type(t) is torch.Tensor and t.device.type == "cpu" for t in tensors)
    assert ckpt["args"]["device"] == "cuda"
    np.testing.assert_array_equal(load_policy(path).act(trainer.obs), expected)

    resumed = main(Args(resume=str(path), out=str(tmp_path / "resumed"), total_steps=64,
                        device="cpu", progress=False, tensorboard=False))
    assert resumed["global_step"] == 64
    assert load_checkpoint(resumed["checkpoint"])["args"]["device"] == "cpu"


TINY = ["--num-worlds", "4", "--num-uavs", "3", "--rollout-steps", "16", "--epochs", "1",
        "--minibatch-size", "64", "--total-steps", "64", "--eval-episodes", "4",
        "--checkpoint-every", "1", "--no-tensorboard"]


def seed(row: dict) -> int:
    return row["seed"]


def test_training_sweep_summarises_every_run_and_skips_finished_ones(tmp_path, monkeypatch):
    from mjcorridor.training import sweep as training

    out = tmp_path / "sweep"
    rows = training.cli_main(["--seeds", "0", "1", "--corridors", "1", "--out", str(out), *TINY])
    table = (out / "summary.csv").read_text().splitlines()
    assert table[0].split(",") == list(training.COLUMNS) and len(table) == 1 + 2
    assert sorted((r["seed"], r["steps"]) for r in rows) == [(0, 64), (1, 64)]
    for row in rows:
        ckpt = load_checkpoint(row["checkpoint"])
        assert ckpt["args"]["seed"] == row["seed"] and ckpt["args"]["threads"] == 1
        assert 0.0 <= row["test_arrival"] <= 1.0
    def no_tasks(*args):
        raise AssertionError("a finished run was trained again")

    monkeypatch.setattr(ray_backend, "gather", no_tasks)
    again = training.cli_main(["--seeds", "0", "1", "--corridors", "1", "--out", str(out), *TINY])
    assert sorted(again, key=seed) == sorted(rows, key=seed)
    monkeypatch.undo()
    with pytest.raises(SystemExit, match=r"^error: 1 of 1 runs failed: transrl-1_seed0 "
                                         r"\(ValueError: .* holds a run with lr=0.001"):
        training.cli_main(["--seeds", "0", "--corridors", "1", "--out", str(out), "--lr", "0.01",
                      *TINY])


@pytest.mark.parametrize("address, message", [
    ("127.0.0.1:1", "cannot reach the Ray cluster at 127.0.0.1:1: Connection refused"),
    ("ray://127.0.0.1:1", "cannot reach the Ray cluster at ray://127.0.0.1:1"),
    ("nowhere", "--ray address must be auto, local or HOST:PORT")])
def test_an_unreachable_cluster_is_one_line_at_once_not_a_hang(address, message):
    """What cluster() checks before ray.init (which would retry for minutes)."""
    with pytest.raises(ValueError, match=message) as err:
        ray_backend.check_reachable(address, timeout=5.0)
    assert "\n" not in str(err.value)
    ray_backend.check_reachable(LOCAL)          # Ray's own names are Ray's to resolve
    ray_backend.check_reachable("auto")
