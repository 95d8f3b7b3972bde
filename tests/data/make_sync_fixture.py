"""Write tests/data/sync_trainer.npz: what the synchronous TransRL trainer does for a fixed seed.

    .venv/bin/python tests/data/make_sync_fixture.py

It was generated with the trainer of commit 9cda1b6 (before the asynchronous actor-learner),
which had no ``sync`` option; with a later trainer it runs ``--sync``. tests/test_async.py
checks that the synchronous trainer still reproduces it bit for bit: the first two rollouts
(actions, log-probs, values, rewards) and one update of a ``Trainer``, and a whole tiny
``main`` run (per-update CSV statistics, final parameters, optimiser moments, episode state
and curriculum). Regenerate it only when the environment's dynamics change on purpose.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from mjcorridor.config import EnvConfig  # noqa: E402
from mjcorridor.transrl.checkpoint import load_checkpoint  # noqa: E402
from train.options import Args  # noqa: E402
from train.transrl import Trainer, main  # noqa: E402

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


def digest(x: torch.Tensor) -> np.ndarray:
    """sha256 of a float32 tensor's bytes: equal digests, bitwise equal tensors."""
    return np.array(hashlib.sha256(x.detach().float().contiguous().numpy().tobytes()).hexdigest())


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
        data["trainer/params"] = digest(torch.cat([p.detach().reshape(-1)
                                                   for p in trainer.net.parameters()]))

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
        data["run/adam"] = digest(torch.cat([m.reshape(-1) for m in moments]))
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
    path = ROOT / "tests" / "data" / "sync_trainer.npz"
    np.savez_compressed(path, **record())
    print(f"wrote {path}")
