"""Throughput of the full CorridorBatch step in physics mode (MuJoCo substeps + events +
observations + rewards).

    python -m mjcorridor.physics_bench [--steps 50] [--repeats 3] [--preset default]

Prints UAV-steps per second (B * N per env step) with random actions, median of repeats,
for B in {1, 64} worlds and N in {5, 10} UAVs. Worlds auto-reset, so resets are included.
MuJoCo steps the worlds on all visible cpus (``mujoco.rollout`` threads).
"""

from __future__ import annotations

import argparse
import dataclasses
import os

from .bench import throughput
from .config import EnvConfig, PhysicsConfig

PRESETS = {"default": PhysicsConfig, "ideal": PhysicsConfig.ideal,
           "realistic": PhysicsConfig.realistic}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=50, help="steps per timed run")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs; the median is shown")
    parser.add_argument("--preset", choices=sorted(PRESETS), default="default",
                        help="PhysicsConfig preset")
    args = parser.parse_args(argv)
    physics = PRESETS[args.preset]()
    config = dataclasses.replace(EnvConfig(), physics=physics)
    print(f"physics mode ({args.preset}: {physics.integrator}, {physics.substeps} x "
          f"{physics.timestep:g}), random actions, {os.cpu_count()} cpus visible")
    print(f"{'B':>5} {'N':>4} {'UAV-steps/s':>14}")
    for b in (1, 64):
        for n in (5, 10):
            rate = throughput(b, n, args.steps, args.repeats, "physics", config=config)
            print(f"{b:>5} {n:>4} {rate:>14,.0f}")


if __name__ == "__main__":
    main()
