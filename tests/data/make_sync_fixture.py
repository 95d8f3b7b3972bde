"""Write tests/data/sync_trainer.npz: what the synchronous TransRL trainer does for a fixed seed.

It holds what the trainer of commit 9cda1b6 (before the asynchronous actor-learner, which
had no ``sync`` option) did, as the ``--sync`` trainer of today reproduces it: the first two
rollouts (actions, log-probs, values, rewards) and two updates of a ``Trainer``, and a whole
tiny ``main`` run (per-update CSV statistics, final parameters, optimiser moments, episode
state and curriculum). The file of commit 85a9019 was written by 9cda1b6's trainer on the
development machine (Intel); ``--sync`` reproduced it bit for bit there. On 2026-12-22 this
file was rewritten on an AMD EPYC (AVX2) by ``--sync`` with the whole arrays in place of two
sha256 digests, after checking it against the 85a9019 file: every integer, boolean and
reward equal, every float within float32 rounding (at most 4e-7 of an array's largest value
in the rollouts, 4.3e-4 in the weights after the 12 Adam steps of the run).

    .venv/bin/python tests/data/make_sync_fixture.py

The file also names the machine that wrote it (``machine``): tests/test_async.py asks for
equal bits on a machine with the same name and for float32 agreement elsewhere
(tests/data/machine.py, docs/design.md section 15). Regenerate it
only when the environment's dynamics change on purpose.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from mjcorridor.config import EnvConfig  # noqa: E402
from mjcorridor.training.options import Args  # noqa: E402
from mjcorridor.training.transrl import Trainer, main  # noqa: E402
from mjcorridor.transrl.checkpoint import load_checkpoint  # noqa: E402

sys.path.insert(0, str(ROOT / "tests" / "data"))
from machine import machine  # noqa: E402

TIMING = ("collect_s", "update_s", "wait_s", "env_steps_per_s")
SYNC = {"sync": True} if "sync" in {f.name for f in dataclasses.fields(Args)} else {}


def trainer_args(out: str) -> Args:
    return Args(corridors=2, num_worlds=4, num_uavs=3, rollout_steps=16, epochs=2,
                minibatch_size=48, total_steps=4 * 16 * 2, out=out, checkpoint_every=0,
                validate_every=0, progress=False, tensorboard=False, seed=11, **SYNC)


def run_args(out: str) -> Args:
    return Args(corridors=1, num_worlds=4, num_uavs=3, rollout_steps=16, epochs=2,
                minibatch_size=48, total_steps=4 * 16 * 12, out=out, checkpoint_every=0,
                validate_every=0, progress=False, tensorboard=False, seed=7, promote_window=2,
                promote_rate=0.3, anneal_lr=True, **SYNC)


def flat(tensors) -> np.ndarray:
    return torch.cat([t.detach().reshape(-1) for t in tensors]).numpy()


def record() -> dict[str, np.ndarray]:
    torch.set_num_threads(1)
    data: dict[str, np.ndarray] = {}
    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer(trainer_args(tmp), EnvConfig())
        for k in range(2):
            buf = trainer.collect()
            for name in ("actions", "logp", "values", "rewards", "active", "final_values",
                         "next_values"):
                data[f"rollout{k}/{name}"] = getattr(buf, name)
            data[f"rollout{k}/self"] = buf.obs["self"]
            stats = trainer.update(buf, 0.0)
            data[f"update{k}/stats"] = np.array([stats[s] for s in sorted(stats)
                                                 if s in STATS])
        data["trainer/params"] = flat(trainer.net.parameters())

        result = main(run_args(tmp + "/run"))
        ckpt = load_checkpoint(result["checkpoint"])
        with open(tmp + "/run/progress.csv") as f:
            rows = list(csv.DictReader(f))
        columns = [c for c in rows[0] if c not in TIMING]
        data["run/columns"] = np.array(columns)
        data["run/progress"] = np.array([[float(r[c]) for c in columns] for r in rows])
        for name, tensor in ckpt["model"].items():
            data[f"run/model/{name}"] = tensor.numpy()
        moments = [v for s in ckpt["optimizer"]["state"].values() for k, v in sorted(s.items())
                   if k != "step"]
        data["run/adam"] = flat(moments)
        for name in ("positions", "velocities", "status", "corridor_index", "steps"):
            data[f"run/env/{name}"] = ckpt["env"]["batch"][name].numpy()
        data["run/ep_return"] = ckpt["env"]["ep_return"].numpy()
        data["run/zeta"] = np.array(ckpt["curriculum"]["zeta"])
        data["run/window"] = np.array(ckpt["curriculum"]["window"], dtype=float)
        data["run/counters"] = np.array([ckpt["counters"][k] for k in
                                         ("updates", "global_step", "transitions")])
    return data


STATS = ("approx_kl", "clip_fraction", "entropy", "policy_loss", "value_loss")
"""The update statistics of the trainer at 9cda1b6 (later trainers may add more); of
progress.csv every column but the timing ones is kept."""


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default=str(ROOT / "tests" / "data" / "sync_trainer.npz"))
    path = Path(parser.parse_args().out)
    np.savez_compressed(path, machine=np.array(machine()), **record())
    print(f"wrote {path}")
