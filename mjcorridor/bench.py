"""Throughput of the full CorridorBatch step (dynamics + events + observations + rewards).

    python -m mjcorridor.bench [--steps 200] [--repeats 5] [--physics]

Prints UAV-steps per second with random actions, single-threaded, median of repeats, for
B in {1, 64, 256} worlds and N in {5, 10} UAVs. Worlds auto-reset, so resets are included.
Kinematic mode is timed in CPU seconds of the measuring process (it is single-threaded, so
that is its wall time on an idle core, without the noise of other jobs on a shared
machine). Each (B, N) runs in a fresh process: the C allocator's state left by earlier runs
(how much freed memory it keeps) changes the speed by up to 20%, and a fresh process is
what a new training or evaluation run starts from.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from .batch import CorridorBatch
from .config import EnvConfig


def throughput(num_worlds: int, num_uavs: int, steps: int, repeats: int, mode: str = "kinematic",
               route: str | int = 4, seed: int = 0, config: EnvConfig | None = None,
               clock=time.perf_counter) -> float:
    """Median UAV-steps/s (B * N per env step) of `steps` random-action steps over
    `repeats` timed runs, timed with `clock` (wall time by default)."""
    batch = CorridorBatch(num_worlds, num_uavs, route, mode, seed=seed, config=config,
                          auto_reset=True)
    batch.reset()
    rng = np.random.default_rng(seed)
    actions = rng.random((repeats, steps, num_worlds, num_uavs, 3))
    # Random actions breach within a few steps; bias thrust along the flow so that episodes
    # last long enough for the step, not the reset, to dominate as in training.
    actions[..., 0] *= 0.3
    actions[..., 1] *= 0.1
    rates = []
    for r in range(repeats):
        start = clock()
        for t in range(steps):
            batch.step(actions[r, t])
        rates.append(num_worlds * num_uavs * steps / (clock() - start))
    return float(np.median(rates))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=200, help="steps per timed run")
    parser.add_argument("--repeats", type=int, default=5, help="timed runs; the median is shown")
    parser.add_argument("--physics", action="store_true",
                        help="also time physics mode (see mjcorridor.physics_bench)")
    args = parser.parse_args(argv)
    print(f"kinematic mode, random actions, {os.cpu_count()} cpus visible, 1 thread used, "
          "CPU time, a fresh process per row")
    print(f"{'B':>5} {'N':>4} {'UAV-steps/s':>14}")
    spawn = multiprocessing.get_context("spawn")
    for b in (1, 64, 256):
        for n in (5, 10):
            with ProcessPoolExecutor(1, mp_context=spawn) as fresh:
                rate = fresh.submit(throughput, b, n, args.steps, args.repeats,
                                    clock=time.process_time).result()
            print(f"{b:>5} {n:>4} {rate:>14,.0f}")
    if args.physics:
        from .physics_bench import main as physics_main
        physics_main()


if __name__ == "__main__":
    main()
