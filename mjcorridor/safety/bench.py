"""What the safety filter costs: the batch's step with ``EnvConfig.safety`` none, cbf and
rta, timed in one run.

    python -m mjcorridor.safety.bench [--worlds 256] [--uavs 5] [--steps 50] [--repeats 3]
        [--backend numpy|numba]

The setting is the throughput bench's obstacle row (``mjcorridor.bench``): random
4-corridor routes with HTransRL's 4 static + 3 mobile obstacles, random actions, worlds
auto-resetting. Each mode is timed in CPU seconds of this process (single-threaded numpy)
after one untimed step; the median of the repeats is printed, with its ratio to the step
without a filter and the share of UAV-steps the filter changed (the goal of issue 29:
step + filter <= 2x step).
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from ..batch import CorridorBatch
from ..config import BACKENDS, SafetyConfig
from ..scenarios import HTRANSRL

SAFETY_MODES = ("none", "cbf", "rta")


def timed(mode: str, worlds: int, uavs: int, steps: int, backend: str, seed: int = 0
          ) -> tuple[float, float]:
    """CPU seconds per step of `steps` steps with the filter `mode`, and the share of
    flying UAV-steps whose action it changed."""
    config = dataclasses.replace(HTRANSRL, safety=SafetyConfig(mode=mode))
    batch = CorridorBatch(worlds, uavs, seed=seed, auto_reset=True, config=config,
                          backend=backend)
    batch.reset(seed=seed)
    rng = np.random.default_rng(seed)
    batch.step(rng.random((worlds, uavs, 3)))
    changed = flying = 0
    start = time.process_time()
    for _ in range(steps):
        *_, info = batch.step(rng.random((worlds, uavs, 3)))
        flying += int(info["active"].sum())
        if "safety" in info:
            changed += int(info["safety"]["changed"].sum())
    return (time.process_time() - start) / steps, changed / max(flying, 1)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m mjcorridor.safety.bench",
        description="Time CorridorBatch.step with the safety filter off, in CBF form and in "
                    "RTA form (random 4-corridor routes, HTransRL's 4 static + 3 mobile "
                    "obstacles, random actions) and print each mode's ms per step, its "
                    "ratio to the step without a filter and the share of actions changed.")
    parser.add_argument("--worlds", type=int, default=256, help="worlds B (default 256)")
    parser.add_argument("--uavs", type=int, default=5, help="UAVs per world N (default 5)")
    parser.add_argument("--steps", type=int, default=50, help="timed steps (default 50)")
    parser.add_argument("--repeats", type=int, default=3,
                        help="timed runs per mode; the median is printed (default 3)")
    parser.add_argument("--backend", choices=BACKENDS, default="numpy",
                        help="the batch's step backend (default numpy)")
    args = parser.parse_args(argv)
    for name in ("worlds", "uavs", "steps", "repeats"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be a positive integer, got {getattr(args, name)}")
    print(f"B = {args.worlds}, N = {args.uavs}, {args.steps} steps, median of "
          f"{args.repeats}, backend {args.backend}, CPU time")
    base = None
    for mode in SAFETY_MODES:
        runs = [timed(mode, args.worlds, args.uavs, args.steps, args.backend, seed)
                for seed in range(args.repeats)]
        ms = 1e3 * float(np.median([t for t, _ in runs]))
        base = ms if base is None else base
        share = float(np.mean([c for _, c in runs]))
        print(f"  {mode:4s}  {ms:8.2f} ms/step  x{ms / base:5.2f}  changed {share:6.1%}",
              flush=True)


if __name__ == "__main__":
    main()
