"""Throughput of the full CorridorBatch step (dynamics + events + observations + rewards).

    python -m mjcorridor.bench [--mode kinematic|physics|both] [--steps N] [--repeats N]
        [--preset default|ideal|realistic]

Prints UAV-steps per second (B * N per env step) with random actions, median of repeats.
Worlds auto-reset, so resets are included.

Kinematic mode (default 200 steps, 5 repeats), B in {1, 64, 256} worlds and N in {5, 10}
UAVs on random 4-corridor routes, then with HTransRL's 4 static + 3 mobile obstacles
(B = 256, N = 5) and the htransrl-l21 scenario (B = 64, N = 12 and 36), single-threaded,
timed in CPU seconds of the measuring process (it is single-threaded, so that is its wall
time on an idle core, without the noise of other jobs on a shared machine). Each (B, N)
runs in a fresh process: the C allocator's state left by earlier runs (how much freed
memory it keeps) changes the speed by up to 20%, and a fresh process is what a new
training or evaluation run starts from.

Physics mode (MuJoCo substeps; default 50 steps, 3 repeats, the --preset PhysicsConfig),
B in {1, 64} and N in {5, 10}, timed in wall time: MuJoCo steps the worlds on all visible
cpus (``mujoco.rollout`` threads). Then one row of quadrotors (``PhysicsConfig.quadrotor()``,
the flight controller at every substep) at B = 64, N = 5, unless --preset quadrotor already
gave the whole table of them.
"""

from __future__ import annotations

import argparse
import dataclasses
import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from . import cli
from .batch import CorridorBatch
from .config import EnvConfig, PhysicsConfig
from .scenarios import HTRANSRL

PRESETS = {"default": PhysicsConfig, "ideal": PhysicsConfig.ideal,
           "realistic": PhysicsConfig.realistic, "quadrotor": PhysicsConfig.quadrotor}
QUADROTOR_ROW = (64, 5)
"""(B, N) of the physics table's quadrotor row."""
MODES = ("kinematic", "physics", "both")
DEFAULTS = {"kinematic": (200, 5), "physics": (50, 3)}
"""Per mode: (steps per timed run, timed runs) when --steps / --repeats are not given."""


def throughput(num_worlds: int, num_uavs: int, steps: int, repeats: int, mode: str = "kinematic",
               route: str | int = 4, seed: int = 0, config: EnvConfig | None = None,
               clock=time.perf_counter, scenario: str | None = None) -> float:
    """Median UAV-steps/s (B * N per env step) of `steps` random-action steps over
    `repeats` timed runs, timed with `clock` (wall time by default). scenario: a named
    scenario instead of route and config."""
    if scenario is not None:
        batch = CorridorBatch(num_worlds, num_uavs, mode=mode, seed=seed, auto_reset=True,
                              scenario=scenario)
    else:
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


KINEMATIC_ROWS = (
    [("4 corridors", b, n, {}) for b in (1, 64, 256) for n in (5, 10)]
    + [("4 corridors, 4+3 obstacles", 256, 5, {"config": HTRANSRL}),
       ("htransrl-l21", 64, 12, {"scenario": "htransrl-l21"}),
       ("htransrl-l21", 64, 36, {"scenario": "htransrl-l21"})])
"""(label, B, N, throughput options) of the kinematic table's rows: random 4-corridor routes
without obstacles, the same with HTransRL's obstacles, and the HTransRL level-21 scenario."""


def bench_kinematic(steps: int, repeats: int) -> None:
    """Print the kinematic table: CPU time, each row in a fresh process."""
    print(f"kinematic mode, random actions, {steps} steps x {repeats} repeats, "
          f"{os.cpu_count()} cpus visible, 1 thread used, CPU time, a fresh process per row")
    print(f"{'setting':<27} {'B':>5} {'N':>4} {'UAV-steps/s':>14}")
    spawn = multiprocessing.get_context("spawn")
    for label, b, n, options in KINEMATIC_ROWS:
        with ProcessPoolExecutor(1, mp_context=spawn) as fresh:
            rate = fresh.submit(throughput, b, n, steps, repeats, clock=time.process_time,
                                **options).result()
        print(f"{label:<27} {b:>5} {n:>4} {rate:>14,.0f}", flush=True)


def bench_physics(steps: int, repeats: int, preset: str) -> None:
    """Print the physics table: wall time, in this process."""
    physics = PRESETS[preset]()
    config = dataclasses.replace(EnvConfig(), physics=physics)
    print(f"physics mode ({preset}: {physics.body}, {physics.integrator}, {physics.substeps} x "
          f"{physics.timestep:g}), random actions, {steps} steps x {repeats} repeats, "
          f"{os.cpu_count()} cpus visible, wall time")
    print(f"{'B':>5} {'N':>4} {'UAV-steps/s':>14}")
    for b in (1, 64):
        for n in (5, 10):
            rate = throughput(b, n, steps, repeats, "physics", config=config)
            print(f"{b:>5} {n:>4} {rate:>14,.0f}", flush=True)
    if preset != "quadrotor":
        quad = PhysicsConfig.quadrotor()
        b, n = QUADROTOR_ROW
        rate = throughput(b, n, steps, repeats, "physics",
                          config=dataclasses.replace(EnvConfig(), physics=quad))
        print(f"{b:>5} {n:>4} {rate:>14,.0f}  quadrotor ({quad.integrator}, {quad.substeps} x "
              f"{quad.timestep:g}, controller every substep)", flush=True)


def main(argv: list[str] | None = None) -> None:
    parser = cli.ArgumentParser(prog="python -m mjcorridor.bench", description=__doc__)
    parser.add_argument("--mode", choices=MODES, default="kinematic", help="which tables")
    parser.add_argument("--steps", type=cli.positive_int, default=argparse.SUPPRESS,
                        help="steps per timed run (default: 200 kinematic, 50 physics)")
    parser.add_argument("--repeats", type=cli.positive_int, default=argparse.SUPPRESS,
                        help="timed runs; the median is shown (default: 5 kinematic, "
                             "3 physics)")
    parser.add_argument("--preset", choices=sorted(PRESETS), default="default",
                        help="PhysicsConfig preset of physics mode")
    args = parser.parse_args(argv)
    for mode in ("kinematic", "physics"):
        if args.mode not in (mode, "both"):
            continue
        steps = getattr(args, "steps", DEFAULTS[mode][0])
        repeats = getattr(args, "repeats", DEFAULTS[mode][1])
        if mode == "kinematic":
            bench_kinematic(steps, repeats)
        else:
            bench_physics(steps, repeats, args.preset)


if __name__ == "__main__":
    cli.run(main)
