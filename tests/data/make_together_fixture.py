"""Write tests/data/together_episodes.npz: whole episodes of CorridorBatch before traffic existed.

    .venv/bin/python tests/data/make_together_fixture.py

Generated with the batch of commit af9a3dc (before TrafficConfig). tests/test_traffic.py
checks that the default traffic ("together") still gives these trajectories bit for bit:
kinematic mode on random 4-corridor routes with auto-reset, with obstacles, and physics
mode, each with seeded random actions. Regenerate only when the dynamics change on purpose.
"""

from __future__ import annotations

import hashlib
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

import mjcorridor as mjc  # noqa: E402

CASES = {
    "kinematic": dict(num_worlds=4, num_uavs=6, route=4, mode="kinematic", steps=120),
    "obstacles": dict(num_worlds=3, num_uavs=5, route="cttc", mode="kinematic", steps=80,
                      obstacles=mjc.ObstacleConfig(static=2, mobile=2)),
    "physics": dict(num_worlds=2, num_uavs=4, route="cttc", mode="physics", steps=40),
}


def digest(*arrays: np.ndarray) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def run(case: dict, config: mjc.EnvConfig | None = None) -> dict[str, np.ndarray]:
    """Positions, velocities, status and rewards of every step, and one digest of the
    observations and terminations of every step."""
    case = dict(case)
    steps, obstacles = case.pop("steps"), case.pop("obstacles", None)
    config = config or mjc.EnvConfig()
    if obstacles is not None:
        config = replace(config, obstacles=obstacles)
    batch = mjc.CorridorBatch(seed=3, config=config, auto_reset=True, **case)
    obs, _ = batch.reset()
    rng = np.random.default_rng(5)
    out = {k: [] for k in ("positions", "velocities", "status", "rewards")}
    digests = [digest(*obs.values())]
    for _ in range(steps):
        actions = rng.random((batch.num_worlds, batch.num_uavs, 3))
        actions[..., 0] *= 0.5
        actions[..., 1] *= 0.15
        obs, rewards, term, trunc, info = batch.step(actions)
        out["positions"].append(batch.positions.copy())
        out["velocities"].append(batch.velocities.copy())
        out["status"].append(batch.status.copy())
        out["rewards"].append(rewards)
        digests.append(digest(*obs.values(), term, trunc, info["done_worlds"]))
    return {**{k: np.stack(v) for k, v in out.items()}, "digest": np.array(digests)}


def main() -> None:
    data = {f"{name}/{key}": value for name, case in CASES.items()
            for key, value in run(case).items()}
    np.savez_compressed(ROOT / "tests" / "data" / "together_episodes.npz", **data)


if __name__ == "__main__":
    main()
