"""Write tests/data/together_episodes.npz: whole episodes of CorridorBatch before traffic existed.

    .venv/bin/python tests/data/make_together_fixture.py

Generated with the batch of commit af9a3dc (before TrafficConfig). tests/test_traffic.py
checks that the default traffic ("together") still gives these trajectories: kinematic mode
on random 4-corridor routes with auto-reset, with obstacles, and physics mode, each with
seeded random actions. On 2026-12-22 the file was rewritten on an AMD EPYC by today's batch,
which reproduced the af9a3dc file's trajectories and observation digests bit for bit there:
the digests made way for the observations' masks and a fixed random projection of their
float arrays, which can be compared within rounding on another machine, and the file names
the machine that wrote it (tests/data/machine.py, docs/design.md section 15). Regenerate
only when the dynamics change on purpose.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

import mjcorridor as mjc  # noqa: E402

sys.path.insert(0, str(ROOT / "tests" / "data"))
from machine import machine  # noqa: E402

CASES = {
    "kinematic": dict(num_worlds=4, num_uavs=6, route=4, mode="kinematic", steps=120),
    "obstacles": dict(num_worlds=3, num_uavs=5, route="cttc", mode="kinematic", steps=80,
                      obstacles=mjc.ObstacleConfig(static=2, mobile=2)),
    "physics": dict(num_worlds=2, num_uavs=4, route="cttc", mode="physics", steps=40),
}


def projection(obs: dict[str, np.ndarray]) -> np.ndarray:
    """Each float observation array's dot product with fixed N(0, 1) weights: any change of
    any element moves it, and float rounding moves it by a rounding error."""
    return np.array([np.dot(obs[k].ravel(), np.random.default_rng(i).standard_normal(
        obs[k].size)) for i, k in enumerate(sorted(obs)) if obs[k].dtype.kind == "f"])


def run(case: dict, config: mjc.EnvConfig | None = None) -> dict[str, np.ndarray]:
    """Positions, velocities, status, rewards, terminations, truncations and finished worlds
    of every step; the observations of every step as their masks and projections."""
    case = dict(case)
    steps, obstacles = case.pop("steps"), case.pop("obstacles", None)
    config = config or mjc.EnvConfig()
    if obstacles is not None:
        config = replace(config, obstacles=obstacles)
    batch = mjc.CorridorBatch(seed=3, config=config, auto_reset=True, **case)
    obs, _ = batch.reset()
    rng = np.random.default_rng(5)
    out = {k: [] for k in ("positions", "velocities", "status", "rewards", "terminations",
                           "truncations", "done_worlds")}
    masks, projections = [obs["mask"]], [projection(obs)]
    for _ in range(steps):
        actions = rng.random((batch.num_worlds, batch.num_uavs, 3))
        actions[..., 0] *= 0.5
        actions[..., 1] *= 0.15
        obs, rewards, term, trunc, info = batch.step(actions)
        out["positions"].append(batch.positions.copy())
        out["velocities"].append(batch.velocities.copy())
        out["status"].append(batch.status.copy())
        out["rewards"].append(rewards)
        for key, value in (("terminations", term), ("truncations", trunc),
                           ("done_worlds", info["done_worlds"])):
            out[key].append(value)
        masks.append(obs["mask"])
        projections.append(projection(obs))
    return {**{k: np.stack(v) for k, v in out.items()}, "mask": np.stack(masks),
            "projection": np.stack(projections)}


def main() -> None:
    data = {f"{name}/{key}": value for name, case in CASES.items()
            for key, value in run(case).items()}
    np.savez_compressed(ROOT / "tests" / "data" / "together_episodes.npz",
                        machine=np.array(machine()), **data)


if __name__ == "__main__":
    main()
