"""Kinematic against physics mode: one policy, the same seeds and routes, both modes.

    python -m eval.compare_modes [--policy PATH.pt] [--preset ideal realistic quadrotor]
        [--episodes 200] [--route cttc | --scenario htransrl-l21] [--num-uavs 5] [--seed 0]
        [--safety none|cbf|rta] [--weather moderate [--gust-rate 0.05]] [--out out/compare]

Outcome rates: `mjcorridor.evaluate` runs the policy (deterministic) for the same episodes
(same seeds, so the same routes and spawns) in kinematic mode and in physics mode with
each PhysicsConfig preset (``quadrotor``: Crazyflie class quadrotors on four rotors, flown
by ``mjcorridor.control``'s flight controller from the same acceleration commands).
Written to OUT/compare.md and OUT/compare.csv: per-UAV arrival, collision, breach,
obstacle-hit and timeout rates and the mean travel time (env steps) of arrived UAVs, with
the episodes and UAVs (N x episodes) of each row and the 95% Wilson interval of its
arrival rate (intervals.py). --safety cbf or rta flies the policy through the safety filter
(docs/safety.md) in every mode (the divergence runs too): the table then adds each mode's
intervention rate (flying UAV-steps whose action it changed) and its infeasible UAV-steps,
so that physics mode's residual violations under the filter can be set against
kinematic mode's. --weather INTENSITY (Dryden turbulence) and --gust-rate (discrete gusts of
--gust-amplitude over --gust-length) fly both modes in the same seeded air
(WeatherConfig(units="paper") at weather_runs.ALTITUDE, 90 m, the corridors' height in
SI); physics mode then flies each preset with the air-relative drag the air acts through
(weather_runs.air_drag: point bodies weather_runs.PAPER_POINT_DRAG per unit of mass,
quadrotors config.CRAZYFLIE_DRAG, MuJoCo's fluid drag off).

Trajectory divergence: the policy flies the same --divergence-worlds worlds (same seed,
so the same initial state) once in each mode, each mode in its own closed loop (the
policy sees that mode's observations). At every env step t, the distance between a UAV's
position in kinematic mode and in physics mode is taken over the UAVs still flying in
both; OUT/divergence.csv and OUT/divergence.png give its mean and max against t per
preset. The ideal preset must give zero (rounding only) and the same rates.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import math
from collections.abc import Callable
from pathlib import Path

import matplotlib
import numpy as np
from tqdm.auto import tqdm

import mjcorridor as mjc
from mjcorridor import cli, shipped
from mjcorridor.config import INTENSITIES, WeatherConfig
from mjcorridor.evaluation import intervals, weather_runs
from mjcorridor.routes import parse_spec
from mjcorridor.scenarios import scenario

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

PRESETS: dict[str, Callable[[], mjc.PhysicsConfig]] = {
    "ideal": mjc.PhysicsConfig.ideal,
    "realistic": mjc.PhysicsConfig.realistic,
    "quadrotor": mjc.PhysicsConfig.quadrotor,
    "default": mjc.PhysicsConfig,
}
RATE_COLUMNS = ("mode", "preset", "episodes", "arrival_rate", "collision_rate", "breach_rate",
                "obstacle_rate", "timeout_rate", "mean_travel_time", "num_uavs",
                "safety", "intervention_rate", "infeasible_steps",
                "arrival_rate_low", "arrival_rate_high")
DIVERGENCE_COLUMNS = ("preset", "step", "flying_in_both", "mean_distance", "max_distance")


@dataclasses.dataclass(frozen=True)
class Setup:
    """What both modes share: the route, the UAV count, the seed, test-mode routes and the
    env config (a scenario's, or the one the policy was trained with, if it says)."""

    route: str | int
    num_uavs: int
    seed: int
    test: bool
    config: mjc.EnvConfig


def mode_config(setup: Setup, preset: str | None) -> tuple[str, mjc.EnvConfig]:
    """(mode, EnvConfig) of kinematic mode (preset None) or physics mode with a preset (in
    weather, with weather_runs.air_drag)."""
    if preset is None:
        return "kinematic", setup.config
    physics = PRESETS[preset]()
    if not setup.config.weather.calm:
        physics = weather_runs.air_drag(physics)
    return "physics", dataclasses.replace(setup.config, physics=physics)


def rates(policy, setup: Setup, preset: str | None, episodes: int, num_worlds: int) -> dict:
    """One row of the rate table (see RATE_COLUMNS)."""
    mode, config = mode_config(setup, preset)
    result = mjc.evaluate(policy, setup.route, setup.num_uavs, episodes, mode, setup.seed,
                          setup.test, config=config, num_worlds=min(num_worlds, episodes),
                          progress=False)
    row = {"mode": mode, "preset": preset or "", "episodes": episodes,
           **{k: getattr(result, k) for k in RATE_COLUMNS[3:13]}}
    return {**row, **intervals.columns(row, setup.num_uavs * episodes)}


def trajectory(policy, setup: Setup, preset: str | None, worlds: int
               ) -> tuple[np.ndarray, np.ndarray]:
    """Closed-loop episode of `worlds` worlds: positions (T+1, B, N, 3) after each env step
    (t = 0 the spawn) and which UAVs fly then (T+1, B, N)."""
    mode, config = mode_config(setup, preset)
    batch = mjc.CorridorBatch(worlds, setup.num_uavs, setup.route, mode, config=config,
                              test=setup.test)
    obs, _ = batch.reset(setup.seed)
    positions, flying = [batch.positions.copy()], [batch.status == mjc.FLYING]
    while flying[-1].any():
        obs, *_ = batch.step(np.clip(policy.act(obs, deterministic=True), 0.0, 1.0))
        positions.append(batch.positions.copy())
        flying.append(batch.status == mjc.FLYING)
    return np.stack(positions), np.stack(flying)


def divergence(first: tuple[np.ndarray, np.ndarray], second: tuple[np.ndarray, np.ndarray]
               ) -> dict[str, np.ndarray]:
    """Per env step: UAVs flying in both runs, mean and max distance between their positions
    (NaN where none flies in both). Runs are (positions, flying) from `trajectory`."""
    steps = max(len(first[1]), len(second[1]))
    pad = [np.concatenate([f, np.zeros((steps - len(f),) + f.shape[1:], dtype=bool)])
           for _, f in (first, second)]
    both = pad[0] & pad[1]                                                  # (T+1, B, N)
    common = min(len(first[0]), len(second[0]))
    distance = np.zeros(both.shape)
    distance[:common] = np.linalg.norm(first[0][:common] - second[0][:common], axis=-1)
    count = both.sum(axis=(1, 2))
    total = np.where(both, distance, 0.0).sum(axis=(1, 2))
    largest = np.where(both, distance, -np.inf).max(axis=(1, 2))
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(count > 0, total / count, np.nan)
    return {"step": np.arange(steps), "flying_in_both": count, "mean_distance": mean,
            "max_distance": np.where(count > 0, largest, np.nan)}


def markdown(rows: list[dict], title: str) -> str:
    """The rate table under `title`: a row per mode and preset, its episodes and UAVs, the
    arrival rate with its 95% Wilson interval in brackets; where a row flew a safety filter
    (its "safety" column; rows without one, as older CSVs, flew none), the filter, its
    intervention rate and infeasible UAV-steps too."""
    filtered = any(r.get("safety", "none") not in ("none", "") for r in rows)
    extra = " safety | intervention rate | infeasible UAV-steps |" if filtered else ""
    lines = [f"{title}\n", "| mode | preset | episodes | UAVs | arrival [95% interval] | "
             "collision | breach | obstacle | timeout | mean travel time (steps) |" + extra,
             "|---|---|---|---|---|---|---|---|---|---|" + "---|" * (3 if filtered else 0)]
    for r in rows:
        trials = int(r["num_uavs"]) * int(r["episodes"])
        lines.append(f"| {r['mode']} | {r['preset'] or '-'} | {r['episodes']} | {trials} | "
                     f"{intervals.text(r['arrival_rate'], trials)} | "
                     f"{r['collision_rate']:.3f} | {r['breach_rate']:.3f} | "
                     f"{r['obstacle_rate']:.3f} | {r['timeout_rate']:.3f} | "
                     f"{r['mean_travel_time']:.1f} |" + (
                         f" {r.get('safety') or 'none'} | "
                         f"{float(r.get('intervention_rate') or 0.0):.3f} | "
                         f"{r.get('infeasible_steps') or 0} |" if filtered else ""))
    return "\n".join(lines) + "\n"


def plot(series: dict[str, dict[str, np.ndarray]], title: str, path: Path) -> None:
    """One panel per preset: mean and max distance against env step."""
    fig, axes = plt.subplots(len(series), 1, figsize=(6.4, 2.6 * len(series) + 0.6),
                             squeeze=False)
    for ax, (preset, d) in zip(axes[:, 0], series.items(), strict=True):
        ax.plot(d["step"], d["mean_distance"], label="mean")
        ax.plot(d["step"], d["max_distance"], label="max", linestyle="--")
        ax.set_title(f"physics ({preset}) vs kinematic", fontsize=9)
        ax.set_ylabel("distance")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper left")
    axes[-1, 0].set_xlabel("env step (UAVs flying in both modes)")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def weather_text(weather: WeatherConfig) -> str:
    """'moderate turbulence, gusts of 5 m/s over 30 m at 0.05/s, at 90 m'."""
    parts = [f"{weather.intensity} turbulence"] if weather.intensity != "none" else []
    if weather.gust_rate > 0:
        parts.append(f"gusts of {weather.gust_amplitude:g} m/s over {weather.gust_length:g} m "
                     f"at {weather.gust_rate:g}/s")
    return ", ".join(parts) + f", at {weather.altitude:g} m"


def write_csv(path: Path, columns: tuple[str, ...], rows: list[dict]) -> None:
    """The rows under the `columns` that some row has (a CSV written before a column was
    kept is rewritten as it was)."""
    columns = tuple(c for c in columns if any(c in r for r in rows))
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """The options; a bad one is one ``error:`` line and exit status 2."""
    parser = cli.ArgumentParser(prog="mjcorridor compare", description=__doc__)
    parser.add_argument("--policy", default=None, metavar="PATH.pt|NAME",
                        help="TransRL checkpoint or shipped policy name to fly "
                             "(mjcorridor.load_policy); default: the scripted baseline")
    parser.add_argument("--preset", nargs="+", choices=sorted(PRESETS),
                        default=["ideal", "realistic"],
                        help="PhysicsConfig presets of physics mode to compare with kinematic "
                             "mode")
    parser.add_argument("--episodes", type=cli.positive_int, default=200,
                        help="episodes per mode and preset for the rate table")
    parser.add_argument("--route", default=None,
                        help="route letters ('c' cylinder, 't' torus) or a corridor count "
                             "(default: cttc)")
    parser.add_argument("--scenario", default=None,
                        help="a named scenario (mjcorridor.scenarios, e.g. htransrl-l21) "
                             "instead of --route and --test: its route, obstacles and "
                             "observation (default: the route in the env config the policy "
                             "was trained with)")
    parser.add_argument("--num-uavs", type=cli.positive_int, default=5, help="UAVs per world (N)")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the episodes and of the divergence worlds")
    parser.add_argument("--test", action=argparse.BooleanOptionalAction, default=None,
                        help="the paper's test-mode routes (default) or training-mode ones")
    parser.add_argument("--num-worlds", type=cli.positive_int, default=100,
                        help="episodes run at once (a batch of worlds) for the rate table")
    parser.add_argument("--divergence-worlds", type=cli.positive_int, default=32,
                        help="worlds (episodes) flown in both modes for the divergence plot")
    cli.add_safety(parser)
    parser.add_argument("--weather", choices=INTENSITIES, default="none",
                        help="Dryden turbulence intensity of both modes (paper units, at "
                             f"{weather_runs.ALTITUDE:g} m)")
    parser.add_argument("--gust-rate", type=cli.non_negative_float, default=0.0,
                        help="discrete gusts' onsets per second (0: none)")
    parser.add_argument("--gust-amplitude", type=cli.positive_float,
                        default=weather_runs.GUST_AMPLITUDE, help="gusts' peak speed (m/s)")
    parser.add_argument("--gust-length", type=cli.positive_float,
                        default=weather_runs.GUST_LENGTH,
                        help="gusts' frozen distance to the peak (m)")
    parser.add_argument("--out", type=Path, default=Path("out") / "compare",
                        help="output folder (the shipped tables: --out results/compare)")
    args = parser.parse_args(argv)
    try:
        args.weather = WeatherConfig(intensity=args.weather, altitude=weather_runs.ALTITUDE,
                                     gust_rate=args.gust_rate,
                                     gust_amplitude=args.gust_amplitude,
                                     gust_length=args.gust_length)
    except ValueError as err:
        parser.error(str(err))
    if args.policy is not None:
        try:
            args.policy = shipped.existing(args.policy)
        except (ValueError, FileNotFoundError) as err:
            parser.error(str(err))
    if args.scenario is not None:
        if args.route is not None or args.test is not None:
            parser.error("--scenario sets the route and test mode: do not also give "
                         + ("--route" if args.route is not None else "--test/--no-test"))
        try:
            scenario(args.scenario)
        except ValueError as err:
            parser.error(f"argument --scenario: {err}")
        return args
    args.route = "cttc" if args.route is None else args.route
    args.test = True if args.test is None else args.test
    try:
        parse_spec(int(args.route) if args.route.isdigit() else args.route,
                   np.random.default_rng(0))
    except ValueError as err:
        parser.error(f"argument --route: {err}")
    return args


def main(argv: list[str] | None = None) -> Path:
    """Run the comparison; returns the output folder."""
    args = parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)      # a bad --out fails before the runs
    policy = mjc.ScriptedPolicy() if args.policy is None else mjc.load_policy(args.policy)
    if args.scenario is not None:
        preset = scenario(args.scenario)
        setup = Setup(preset.route, args.num_uavs, args.seed, preset.test, preset.config)
        where = f"scenario {args.scenario}"
    else:
        route = int(args.route) if args.route.isdigit() else args.route
        trained_on = getattr(policy, "env_config", None)
        setup = Setup(route, args.num_uavs, args.seed, args.test,
                      trained_on or mjc.EnvConfig())
        where = f"route {args.route} ({'test' if args.test else 'training'} mode)"
    if args.safety != "none":
        setup = dataclasses.replace(setup, config=dataclasses.replace(
            setup.config, safety=mjc.SafetyConfig(mode=args.safety)))
    setup = dataclasses.replace(setup, config=dataclasses.replace(setup.config,
                                                                  weather=args.weather))
    presets = list(dict.fromkeys(args.preset))
    jobs = [("rates", p) for p in [None, *presets]] + [("trajectory", p)
                                                       for p in [None, *presets]]
    rows, runs = [], {}
    with tqdm(jobs, desc="compare modes", unit="run") as bar:
        for kind, preset in bar:
            bar.set_postfix_str(f"{kind} {preset or 'kinematic'}")
            if kind == "rates":
                rows.append(rates(policy, setup, preset, args.episodes, args.num_worlds))
            else:
                runs[preset] = trajectory(policy, setup, preset, args.divergence_worlds)
    series = {p: divergence(runs[None], runs[p]) for p in presets}
    label = "scripted baseline" if args.policy is None else str(args.policy)
    title = (f"{label}, {where}, N = {args.num_uavs}, seed {args.seed}"
             + (f", safety filter {args.safety}" if args.safety != "none" else "")
             + ("" if args.weather.calm else f", {weather_text(args.weather)}"))
    write_csv(args.out / "compare.csv", RATE_COLUMNS, rows)
    (args.out / "compare.md").write_text(markdown(
        rows, f"Kinematic vs physics mode: {title}, {args.episodes} episodes, per-UAV rates"))
    write_csv(args.out / "divergence.csv", DIVERGENCE_COLUMNS,
              [{"preset": p, **{k: v[t].item() for k, v in d.items()}}
               for p, d in series.items() for t in range(len(d["step"]))])
    plot(series, f"{title}, {args.divergence_worlds} worlds", args.out / "divergence.png")
    print((args.out / "compare.md").read_text())
    for preset, d in series.items():
        worst = np.nanmax(d["max_distance"]) if np.isfinite(d["max_distance"]).any() else math.nan
        print(f"divergence {preset}: largest distance {worst:.3g} over "
              f"{len(d['step']) - 1} steps")
    return args.out
