"""Throughput of the full CorridorBatch step (dynamics + events + observations + rewards).

    python -m mjcorridor.bench [--mode kinematic|physics|both|scaling|train|all]
        [--steps N] [--repeats N] [--preset default|ideal|realistic]
        [--backend numpy|numba|both] [--quick] [--plot PATH]

Prints UAV-steps per second (B * N per env step) with random actions, median of repeats.
Worlds auto-reset, so resets are included. --backend both (numba installed) prints the
numpy reference and the compiled backend (CorridorBatch(backend="numba")) side by side,
with their ratio (numba / numpy) per row. --quick is a smoke run: 3 steps, 1 repeat, the
scaling rows up to N = 300.

Kinematic mode (default 200 steps, 5 repeats), B in {1, 64, 256} worlds and N in {5, 10}
UAVs on random 4-corridor routes, then with HTransRL's 4 static + 3 mobile obstacles
(B = 256, N = 5) and the htransrl-l21 scenario (B = 64, N = 12 and 36), single-threaded,
timed in CPU seconds of the measuring process after one untimed step (which loads the
compiled kernels from numba's cache) (it is single-threaded, so that is its wall
time on an idle core, without the noise of other jobs on a shared machine). Each (B, N)
runs in a fresh process: the C allocator's state left by earlier runs (how much freed
memory it keeps) changes the speed by up to 20%, and a fresh process is what a new
training or evaluation run starts from.

Physics mode (MuJoCo substeps; default 50 steps, 3 repeats, the --preset PhysicsConfig),
B in {1, 64} and N in {5, 10}, timed in wall time: MuJoCo steps the worlds on all visible
cpus (``mujoco.rollout`` threads). Then one row of quadrotors (``PhysicsConfig.quadrotor()``,
the flight controller at every substep) at B = 64, N = 5, unless --preset quadrotor already
gave the whole table of them. Then the weather rows (WEATHER_ROWS), per body of the SI
delivery regime (``EnvConfig.delivery``, its air-relative drag): calm air without the drag,
calm air with it, and moderate turbulence with gusts, timed in turns (a round of steps of
each in every repeat) in CPU time (all threads of the process: steadier than wall time on
a loaded machine), each row's time per step over the first's.

Scaling (--mode scaling), B = 1 world of N = 36 ... 10,000 UAVs in continuous Poisson
traffic (N / 50 departures per step) on a long route (8 cylinders of radius 10, 40 to 80
long): SCALING_WARMUP untimed steps launch the flights, then the timed steps, each (N,
backend) in a fresh process, with its peak RSS (MB). The numpy path compares all pairs
(memory and time grow as N^2): it runs up to N = NUMPY_SCALING_MAX. --plot PATH writes
the rows as a log-log figure (PNG): microseconds per UAV-step and peak RSS against N, one
line per backend.

Training (--mode train), the collection speed of ``python -m mjcorridor train --sync``
(64 worlds x 5 UAVs of 4-corridor routes, no validation; default 8,192 env steps, two
updates, 1 run per backend, the backends alternating round after round), each run a fresh
process, wall time: the trainer's env steps/s, its share of the time spent collecting
rollouts (whole percent), and env steps per second of collection (the first over the
second); --steps does not apply to it. --mode all prints the kinematic, physics, scaling
and training tables in turn.
"""

from __future__ import annotations

import argparse
import dataclasses
import multiprocessing
import os
import resource
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from . import cli
from .batch import CorridorBatch
from .config import CorridorSampling, EnvConfig, PhysicsConfig, TrafficConfig, WeatherConfig
from .kernels import AVAILABLE
from .scenarios import HTRANSRL
from .training import speed

PRESETS = {"default": PhysicsConfig, "ideal": PhysicsConfig.ideal,
           "realistic": PhysicsConfig.realistic, "quadrotor": PhysicsConfig.quadrotor}
QUADROTOR_ROW = (64, 5)
"""(B, N) of the physics table's quadrotor row."""
WEATHER_ROWS = (64, 5)
"""(B, N) of the physics table's weather rows."""
WEATHER = WeatherConfig(intensity="moderate", gust_rate=0.05, gust_amplitude=5.0,
                        gust_length=30.0, units="si")
"""The turbulence of the weather rows (at the delivery regime's 90 m)."""
MODES = ("kinematic", "physics", "both", "scaling", "train", "all")
TABLES = {"both": ("kinematic", "physics"), "all": ("kinematic", "physics", "scaling", "train")}
"""The tables of the modes that print several (any other mode prints its own)."""
DEFAULTS = {"kinematic": (200, 5), "physics": (50, 3), "scaling": (20, 3), "train": (8192, 1)}
"""Per table: (steps per timed run, timed runs) when --steps / --repeats are not given (train:
env steps per training run, runs per backend)."""
QUICK = (3, 1)
"""(steps, repeats) of --quick (train: QUICK_TRAIN)."""
TRAIN_OPTIONS = ("--num-worlds", "64")
QUICK_TRAIN = (128, 1, ("--num-worlds", "8", "--rollout-steps", "16"))
"""(env steps, runs, trainer options) of the training table under --quick: one update."""
SCALING_N = (36, 100, 300, 1000, 3000, 10000)
QUICK_SCALING_N = (36, 300)
NUMPY_SCALING_MAX = 3000
SCALING_WARMUP = 60
SCALING_ROUTE = "c" * 8
SCALING_CONFIG = dataclasses.replace(
    EnvConfig(), corridors=CorridorSampling(radius=10.0, l_min=40.0, dl=40.0, major_min=40.0,
                                            major_max=80.0))


def scaling_config(num_uavs: int) -> EnvConfig:
    """The scaling rows' config: continuous Poisson traffic of N / 50 departures per step."""
    return dataclasses.replace(SCALING_CONFIG, traffic=TrafficConfig(
        schedule="poisson", rate=num_uavs / 50, continuous=True, horizon=10 ** 6))


def random_actions(rng: np.random.Generator, num_worlds: int, num_uavs: int) -> np.ndarray:
    """Random actions (B, N, 3) with the thrust biased along the flow: unbiased ones breach
    within a few steps, and the episodes must last long enough for the step, not the reset,
    to dominate, as in training."""
    a = rng.random((num_worlds, num_uavs, 3))
    a[..., 0] *= 0.3
    a[..., 1] *= 0.1
    return a


def throughput(num_worlds: int, num_uavs: int, steps: int, repeats: int, mode: str = "kinematic",
               route: str | int = 4, seed: int = 0, config: EnvConfig | None = None,
               clock=time.perf_counter, scenario: str | None = None, backend: str = "numpy",
               warmup: int = 0) -> float:
    """Median UAV-steps/s (B * N per env step) of `steps` random-action steps over
    `repeats` timed runs, timed with `clock` (wall time by default), after `warmup`
    untimed steps. scenario: a named scenario instead of route and config. backend: the
    CorridorBatch backend."""
    if scenario is not None:
        batch = CorridorBatch(num_worlds, num_uavs, mode=mode, seed=seed, auto_reset=True,
                              scenario=scenario, backend=backend)
    else:
        batch = CorridorBatch(num_worlds, num_uavs, route, mode, seed=seed, config=config,
                              auto_reset=True, backend=backend)
    batch.reset()
    rng = np.random.default_rng(seed)

    def actions() -> np.ndarray:
        return random_actions(rng, num_worlds, num_uavs)

    for _ in range(warmup):
        batch.step(actions())
    rates = []
    for _ in range(repeats):
        drawn = [actions() for _ in range(steps)]
        start = clock()
        for a in drawn:
            batch.step(a)
        rates.append(num_worlds * num_uavs * steps / (clock() - start))
    return float(np.median(rates))


def _measured(**options) -> tuple[float, float]:
    """throughput(**options) and this process's peak RSS in MB (run in a fresh process)."""
    rate = throughput(**options)
    return rate, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _fresh(**options) -> tuple[float, float]:
    """_measured in a fresh process (spawned: no state of earlier rows)."""
    spawn = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(1, mp_context=spawn) as fresh:
        return fresh.submit(_measured, **options).result()


def backends(choice: str) -> tuple[str, ...]:
    """The backends of --backend `choice` (both: numpy, then numba)."""
    return ("numpy", "numba") if choice == "both" else (choice,)


def _cells(rates: list[float]) -> str:
    """The rate columns of a row: one rate, or numpy, numba and their ratio."""
    if len(rates) == 1:
        return f"{rates[0]:>14,.0f}"
    return f"{rates[0]:>12,.0f} {rates[1]:>12,.0f} {rates[1] / rates[0]:>6.2f}x"


def _header(choice: str) -> str:
    return (f"{'UAV-steps/s':>14}" if choice != "both"
            else f"{'numpy':>12} {'numba':>12} {'ratio':>7}")


KINEMATIC_ROWS = (
    [("4 corridors", b, n, {}) for b in (1, 64, 256) for n in (5, 10)]
    + [("4 corridors, 4+3 obstacles", 256, 5, {"config": HTRANSRL}),
       ("htransrl-l21", 64, 12, {"scenario": "htransrl-l21"}),
       ("htransrl-l21", 64, 36, {"scenario": "htransrl-l21"})])
"""(label, B, N, throughput options) of the kinematic table's rows: random 4-corridor routes
without obstacles, the same with HTransRL's obstacles, and the HTransRL level-21 scenario."""


def bench_kinematic(steps: int, repeats: int, choice: str = "numpy") -> None:
    """Print the kinematic table: CPU time, each row (and backend) in a fresh process."""
    print(f"kinematic mode, random actions, {steps} steps x {repeats} repeats, "
          f"{os.cpu_count()} cpus visible, 1 thread used, CPU time, a fresh process per row")
    print(f"{'setting':<27} {'B':>5} {'N':>4} {_header(choice)}")
    for label, b, n, options in KINEMATIC_ROWS:
        rates = [_fresh(num_worlds=b, num_uavs=n, steps=steps, repeats=repeats,
                        clock=time.process_time, backend=backend, warmup=1, **options)[0]
                 for backend in backends(choice)]
        print(f"{label:<27} {b:>5} {n:>4} {_cells(rates)}", flush=True)


def bench_scaling(steps: int, repeats: int, choice: str, sizes: tuple[int, ...]
                  ) -> list[tuple[int, dict[str, tuple[float, float]]]]:
    """Print the scaling table: B = 1, N growing, CPU time and peak RSS per fresh process.
    Returns per N the (UAV-steps/s, peak RSS MB) of each backend that ran it."""
    print(f"scaling, B = 1, continuous Poisson traffic (N / 50 per step) on {SCALING_ROUTE!r} "
          f"(radius 10), {SCALING_WARMUP} steps untimed, then {steps} steps x {repeats} "
          f"repeats, CPU time; numpy up to N = {NUMPY_SCALING_MAX:,}")
    columns = backends(choice)
    print(f"{'N':>6} {_header(choice)} " + " ".join(f"{b + ' MB':>9}" for b in columns))
    table = []
    for n in sizes:
        done = [_fresh(num_worlds=1, num_uavs=n, steps=steps, repeats=repeats,
                       route=SCALING_ROUTE, config=scaling_config(n), clock=time.process_time,
                       backend=backend, warmup=SCALING_WARMUP)
                if backend == "numba" or n <= NUMPY_SCALING_MAX else None
                for backend in columns]
        if all(d is not None for d in done):
            rates = _cells([d[0] for d in done])
        else:
            rates = f"{'-':>12} {done[-1][0]:>12,.0f} {'-':>7}"
        memory = " ".join(f"{'-' if d is None else f'{d[1]:,.0f}':>9}" for d in done)
        print(f"{n:>6} {rates} {memory}", flush=True)
        table.append((n, {b: d for b, d in zip(columns, done, strict=True) if d is not None}))
    return table


def plot_scaling(table: list[tuple[int, dict[str, tuple[float, float]]]], path: Path,
                 steps: int, repeats: int) -> None:
    """Write the scaling rows as a PNG: microseconds per UAV-step and peak RSS against N,
    log-log, one line per backend."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (cost, memory) = plt.subplots(1, 2, figsize=(10, 4), layout="constrained")
    for backend, marker in (("numpy", "o"), ("numba", "s")):
        rows = [(n, measured[backend]) for n, measured in table if backend in measured]
        if not rows:
            continue
        label = backend + (" (all pairs)" if backend == "numpy" else " (cell lists)")
        sizes = [n for n, _ in rows]
        cost.loglog(sizes, [1e6 / rate for _, (rate, _) in rows], marker=marker, label=label)
        memory.loglog(sizes, [mb for _, (_, mb) in rows], marker=marker, label=label)
    cost.set(xlabel="N (UAVs in one world)", ylabel="CPU microseconds per UAV-step",
             title="cost per UAV-step")
    memory.set(xlabel="N (UAVs in one world)", ylabel="peak RSS of the process (MB)",
               title="memory")
    for ax in (cost, memory):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    fig.suptitle(f"python -m mjcorridor.bench --mode scaling: B = 1, Poisson traffic "
                 f"(N / 50 per step), {steps} steps x {repeats} repeats, median", fontsize=10)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"wrote {path}")


def bench_train(steps: int, repeats: int, choice: str, options: tuple[str, ...]) -> None:
    """Print the training table: `python -m mjcorridor train --sync` per backend, wall time."""
    print(f"training, python -m mjcorridor train --sync --corridors 4 {' '.join(options)} "
          f"--total-steps {steps}, {repeats} run(s) per backend alternating, a fresh process "
          f"each, wall time")
    print(f"{'':<27} {_header(choice)}")
    runs: dict[str, list[dict]] = {backend: [] for backend in backends(choice)}
    with tempfile.TemporaryDirectory() as out:
        for r in range(repeats):
            for backend, done in runs.items():
                command = speed.command("sync", steps, 0, Path(out) / f"{backend}-{r}",
                                        [*options, "--backend", backend])
                done.extend(speed.run([command]))
    rates = [float(np.median([run["rate"] for run in done])) for done in runs.values()]
    shares = [float(np.median([int(run["split"].split("/")[0]) for run in done]))
              for done in runs.values()]
    print(f"{'env steps/s':<27} {_cells(rates)}")
    print(f"{'collection % of the time':<27} "
          + " ".join(f"{share:>12.0f}" for share in shares))
    print(f"{'collection env steps/s':<27} "
          f"{_cells([rate / (share / 100) for rate, share in zip(rates, shares, strict=True)])}",
          flush=True)


def bench_physics(steps: int, repeats: int, preset: str, choice: str = "numpy") -> None:
    """Print the physics table: wall time, in this process."""
    physics = PRESETS[preset]()
    config = dataclasses.replace(EnvConfig(), physics=physics)
    print(f"physics mode ({preset}: {physics.body}, {physics.integrator}, {physics.substeps} x "
          f"{physics.timestep:g}), random actions, {steps} steps x {repeats} repeats, "
          f"{os.cpu_count()} cpus visible, wall time")
    print(f"{'B':>5} {'N':>4} {_header(choice)}")
    for b in (1, 64):
        for n in (5, 10):
            rates = [throughput(b, n, steps, repeats, "physics", config=config, backend=backend,
                                warmup=1)
                     for backend in backends(choice)]
            print(f"{b:>5} {n:>4} {_cells(rates)}", flush=True)
    if preset != "quadrotor":
        quad = PhysicsConfig.quadrotor()
        b, n = QUADROTOR_ROW
        rates = [throughput(b, n, steps, repeats, "physics", backend=backend, warmup=1,
                            config=dataclasses.replace(EnvConfig(), physics=quad))
                 for backend in backends(choice)]
        print(f"{b:>5} {n:>4} {_cells(rates)}  quadrotor ({quad.integrator}, {quad.substeps} "
              f"x {quad.timestep:g}, controller every substep)", flush=True)
    bench_weather(steps, repeats, choice)


def interleaved(configs: list[EnvConfig], num_worlds: int, num_uavs: int, steps: int,
                repeats: int, backend: str, seed: int = 0) -> list[float]:
    """Median physics-mode UAV-steps/s (CPU time of the process, all its threads) of a batch
    per config (random 4-corridor routes, auto-reset, throughput's random actions, one
    untimed step), timed in turns: `steps` steps of each batch in every one of `repeats`
    rounds, so that a change of the machine's load falls on every config alike."""
    batches = []
    for config in configs:
        batch = CorridorBatch(num_worlds, num_uavs, 4, "physics", seed=seed, config=config,
                              auto_reset=True, backend=backend)
        batch.reset()
        batches.append(batch)
    rng = np.random.default_rng(seed)

    def actions() -> np.ndarray:
        return random_actions(rng, num_worlds, num_uavs)

    rates: list[list[float]] = [[] for _ in batches]
    for batch in batches:
        batch.step(actions())
    for _ in range(repeats):
        for batch, done in zip(batches, rates, strict=True):
            drawn = [actions() for _ in range(steps)]
            start = time.process_time()
            for a in drawn:
                batch.step(a)
            done.append(num_worlds * num_uavs * steps / (time.process_time() - start))
    return [float(np.median(done)) for done in rates]


def bench_weather(steps: int, repeats: int, choice: str) -> None:
    """Print the weather rows: per body of EnvConfig.delivery, calm air without drag, calm
    air with the preset's drag, and WEATHER with it, timed in turns (``interleaved``); step
    time over the first row's."""
    b, n = WEATHER_ROWS
    print(f"physics mode, SI delivery regime (EnvConfig.delivery), weather: {WEATHER.intensity}"
          f" turbulence at {EnvConfig.delivery().weather.altitude:g} m, gusts of "
          f"{WEATHER.gust_amplitude:g} m/s at {WEATHER.gust_rate:g}/s; {steps} steps x {repeats} "
          "rounds, the rows of a body in turns, CPU time of the process; step time over the "
          "calm row without drag, per backend")
    labels = ("calm, no drag", "calm, drag", "turbulence and gusts, drag")
    for body in ("point", "quadrotor"):
        base = EnvConfig.delivery(body)
        still = dataclasses.replace(base.physics, body_drag=0.0, rotor_drag=0.0)
        weather = dataclasses.replace(WEATHER, altitude=base.weather.altitude)
        configs = [dataclasses.replace(base, physics=still), base,
                   dataclasses.replace(base, weather=weather)]
        table = [interleaved(configs, b, n, steps, repeats, backend)
                 for backend in backends(choice)]
        for row, label in enumerate(labels):
            rates = [column[row] for column in table]
            cost = " ".join(f"{column[0] / column[row]:.3f}x" for column in table)
            print(f"{b:>5} {n:>4} {_cells(rates)}  {body}, {label} (step time {cost})",
                  flush=True)


def main(argv: list[str] | None = None) -> None:
    parser = cli.ArgumentParser(prog="python -m mjcorridor.bench", description=__doc__)
    parser.add_argument("--mode", choices=MODES, default="kinematic", help="which tables")
    parser.add_argument("--steps", type=cli.positive_int, default=argparse.SUPPRESS,
                        help="steps per timed run (default: 200 kinematic, 50 physics, "
                             "20 scaling; not training's)")
    parser.add_argument("--repeats", type=cli.positive_int, default=argparse.SUPPRESS,
                        help="timed runs; the median is shown (default: 5 kinematic, "
                             "3 physics, 3 scaling, 1 training run per backend)")
    parser.add_argument("--preset", choices=sorted(PRESETS), default="default",
                        help="PhysicsConfig preset of physics mode")
    parser.add_argument("--backend", choices=("numpy", "numba", "both"), default="numpy",
                        help="CorridorBatch backend(s); both: side by side with ratios")
    parser.add_argument("--quick", action="store_true",
                        help=f"smoke run: {QUICK[0]} steps, {QUICK[1]} repeat, scaling up to "
                             f"N = {QUICK_SCALING_N[-1]}, training one update of 8 worlds")
    parser.add_argument("--plot", type=Path, metavar="PATH",
                        help="write the scaling rows as a log-log PNG (cost per UAV-step and "
                             "peak RSS against N); --mode scaling or all")
    args = parser.parse_args(argv)
    if args.backend != "numpy" and not AVAILABLE:
        parser.error(f"--backend {args.backend} needs numba, which is not installed")
    tables = TABLES.get(args.mode, (args.mode,))
    if args.plot is not None and "scaling" not in tables:
        parser.error(f"--plot needs the scaling rows: --mode scaling or all, not {args.mode}")
    for mode in tables:
        steps, repeats = QUICK if args.quick else DEFAULTS[mode]
        if mode == "train" and args.quick:
            steps, repeats = QUICK_TRAIN[:2]
        if mode != "train":  # a training run's length is its own (at least one update)
            steps = getattr(args, "steps", steps)
        repeats = getattr(args, "repeats", repeats)
        if mode == "kinematic":
            bench_kinematic(steps, repeats, args.backend)
        elif mode == "physics":
            bench_physics(steps, repeats, args.preset, args.backend)
        elif mode == "scaling":
            table = bench_scaling(steps, repeats, args.backend,
                                  QUICK_SCALING_N if args.quick else SCALING_N)
            if args.plot is not None:
                plot_scaling(table, args.plot, steps, repeats)
        else:
            bench_train(steps, repeats, args.backend,
                        QUICK_TRAIN[2] if args.quick else TRAIN_OPTIONS)


if __name__ == "__main__":
    cli.run(main)
