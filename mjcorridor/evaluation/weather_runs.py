"""The weather robustness figure (issue 31, results/weather/): arrival and violations against
turbulence intensity and gust rate, per policy, with and without the safety filter.

    mjcorridor weather [--where htransrl-l21 net-diamond-obstacles]
        [--modes kinematic point quadrotor] [--units paper si]
        [--intensities none light moderate severe] [--gust-rates 0.02 0.05]
        [--episodes 30] [--uavs 36] [--backend numba] [--out results/weather]

Cells: on each place (PLACES: htransrl-l21 and net-diamond-obstacles, test mode) the
scripted controller and the best shipped policy for it (TransRL-obstacles, TransRL-networks),
each with --safety none and cbf (SafetyConfig(mode="cbf"), its margin times DELIVERY_SCALE
in SI), in each mode (kinematic; physics with point bodies, PhysicsConfig() with the
air-relative drag PAPER_POINT_DRAG; physics with quadrotors) and units:

- paper: the scenario's EnvConfig, WeatherConfig(units="paper"); physics quadrotors are
  Crazyflie-class (PhysicsConfig.quadrotor() with CRAZYFLIE_DRAG);
- si: the scenario in the SI delivery regime (si_config: EnvConfig.delivery's scaling
  applied to the scenario's own sections, a network layout scaled by DELIVERY_SCALE;
  PhysicsConfig.delivery, the Iris), WeatherConfig(units="si"); the scripted controller's
  separation radius times DELIVERY_SCALE; a trained policy reads its observation with the
  regime's divisors (SIPolicy), the normalised quantities of its training.

The weather is flown on two axes from calm air: Dryden turbulence at each --intensities
(no gusts), and discrete gusts at each --gust-rates (GUST_AMPLITUDE 5 m/s over GUST_LENGTH
30 m, no turbulence), at ALTITUDE 90 m (the corridors' height in SI in both regimes:
EnvConfig.delivery's first entry disc; a paper unit of length is DELIVERY_SCALE m). Every
cell of a place flies the place's seed (SEEDS): the same routes, spawns, obstacles and
weather draws for every policy, filter and weather, so that cells differ only by what they
say. Written to OUT: robustness.csv (one row per cell with the 95% Wilson intervals of
arrival and violations per UAV over its N x episodes UAVs, appended as each cell finishes:
a rerun skips the cells there), robustness.md (the tables) and robustness.png (both rates
against the weather, a line per policy and filter, a panel per mode and units).
"""

from __future__ import annotations

import csv
import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

import mjcorridor as mjc
from mjcorridor import cli, shipped
from mjcorridor.config import (
    CRAZYFLIE_DRAG,
    DELIVERY_SCALE,
    DELIVERY_SPEED_SCALE,
    INTENSITIES,
    SAFETY_MODES,
    EnvConfig,
    PhysicsConfig,
    SafetyConfig,
    WeatherConfig,
)
from mjcorridor.evaluate import SAFETY_COLUMNS
from mjcorridor.evaluation import filter_figure, safety_runs
from mjcorridor.evaluation.capacity import add_backend_option, chosen_backend
from mjcorridor.geometry import Cylinder, PartialTorus
from mjcorridor.networks import LAYOUTS, Network, network
from mjcorridor.policies import ScriptedGains, env_config_for

PLACES = {"htransrl-l21": "transrl-obstacles", "net-diamond-obstacles": "transrl-networks"}
"""Each place's best shipped policy (flown beside the scripted controller)."""
SEEDS = {"htransrl-l21": 3121, "net-diamond-obstacles": 3136}
"""The episodes' seed of every cell of a place (used for nothing else)."""
MODES = ("kinematic", "point", "quadrotor")
"""Kinematic mode, physics mode with point bodies, physics mode with quadrotors."""
UNITS = ("paper", "si")
ALTITUDE = 90.0
"""The weather's altitude (m): the corridors' height in the SI regime."""
GUST_AMPLITUDE, GUST_LENGTH = 5.0, 30.0
"""The discrete gusts' peak speed (m/s) and frozen distance to the peak (m)."""
PAPER_POINT_DRAG = (PhysicsConfig().mass * PhysicsConfig.delivery("point").body_drag
                    / PhysicsConfig.delivery("point").mass * DELIVERY_SCALE
                    / DELIVERY_SPEED_SCALE)
"""The body drag of paper-unit point bodies (0.164 per unit speed for mass 1): the SI point
body's drag time constant m / k_b (1.52 / 0.333 = 4.6 s) in paper time units (0.75 s)."""
KEY = ("where", "units", "mode", "policy", "safety", "intensity", "gust_rate", "num_uavs",
       "episodes", "seed")
RESULTS = ("arrival_rate", "violation_rate", "collision_rate", "obstacle_rate", "breach_rate",
           "timeout_rate", "mean_travel_time", *SAFETY_COLUMNS, "uav_steps", "seconds")
COLUMNS = (*KEY, *RESULTS, *(f"{r}_{end}" for r in safety_runs.RATES
                             for end in ("low", "high")))


def weather_axis(intensities: list[str], gust_rates: list[float]) -> list[tuple[str, float]]:
    """The (intensity, gust rate) of the cells: each intensity without gusts, then each
    gust rate above 0 without turbulence (calm air once, where both axes hold it)."""
    out = [(i, 0.0) for i in intensities] + [("none", float(g)) for g in gust_rates if g > 0]
    return list(dict.fromkeys(out))


def cells(where: list[str], modes: list[str], units: list[str], weather: list[tuple[str, float]],
          episodes: int, num_uavs: int, safety: list[str] = ("none", "cbf"),
          policies: list[str] | None = None) -> list[dict]:
    """The cells in order: by place, units, mode, policy (scripted first), filter, weather;
    the `policies` only (names as PLACES has them and "scripted"; None: both)."""
    return [{"where": w, "units": u, "mode": m, "policy": p, "safety": s, "intensity": i,
             "gust_rate": g, "num_uavs": num_uavs, "episodes": episodes, "seed": SEEDS[w]}
            for w in where for u in units for m in modes for p in ("scripted", PLACES[w])
            if policies is None or p in policies for s in safety for i, g in weather]


def key(cell: dict) -> tuple:
    return tuple(str(cell[k]) for k in KEY)


def scaled_network(net: Network, k: float) -> Network:
    """`net` with every length times k (the same discs, paths and flow)."""
    def scaled(c):
        if isinstance(c, Cylinder):
            return Cylinder(k * c.anchor, c.direction, k * c.radius, k * c.length)
        return PartialTorus(k * c.anchor, c.axis, k * c.entry_center, k * c.exit_center,
                            k * c.radius)
    return Network(tuple(map(scaled, net.corridors)), net.entry_disc, net.exit_disc,
                   net.origins, net.destinations, net.paths)


def si_config(base: EnvConfig, body: str = "point") -> EnvConfig:
    """`base` (a scenario's EnvConfig) in the SI delivery regime: EnvConfig.delivery(body)'s
    scaling applied to base's corridors, observation, spawn and obstacles (its limits,
    physics and calm SI weather those of the regime); si_config(EnvConfig()) is
    EnvConfig.delivery()."""
    k = DELIVERY_SCALE

    def scaled(section, *names: str, factor: float = k):
        return replace(section, **{n: getattr(section, n) * factor for n in names})

    return EnvConfig.delivery(
        body, backend=base.backend, rewards=base.rewards, traffic=base.traffic,
        safety=base.safety,
        corridors=scaled(base.corridors, "radius", "l_min", "dl", "major_min", "major_max",
                         "altitude"),
        observation=scaled(base.observation, "sensing_radius", "position_scale",
                           "radius_scale", "major_scale", "length_scale"),
        spawn=scaled(base.spawn, "spacing", "margin", "depth", "layer_gap"),
        obstacles=scaled(scaled(base.obstacles, "radius", "clearance", "jitter", "margin"),
                         "speed_min", "speed_max", factor=DELIVERY_SPEED_SCALE))


class SIPolicy:
    """A trained policy flown in the SI regime (si_config): its observation layout with the
    divisors of the regime (every length's times DELIVERY_SCALE, speeds over its v_max), so
    that it reads the normalised quantities it was trained on. The layout is checked in the
    paper's units, `paper` (a ValueError naming the field where it does not fit)."""

    def __init__(self, policy, paper: EnvConfig):
        env_config_for(policy, paper)
        self.policy = policy

    def act(self, obs: dict[str, np.ndarray], deterministic: bool = True) -> np.ndarray:
        return self.policy.act(obs, deterministic)


def air_drag(physics: PhysicsConfig) -> PhysicsConfig:
    """A paper-unit physics preset with the air-relative drag the weather acts through:
    point bodies PAPER_POINT_DRAG per unit of mass, quadrotors CRAZYFLIE_DRAG; MuJoCo's
    fluid drag (PhysicsConfig.drag, which feels only the constant wind) off."""
    if physics.body == "quadrotor":
        return replace(physics, drag=0.0, **CRAZYFLIE_DRAG)
    return replace(physics, drag=0.0, body_drag=PAPER_POINT_DRAG * physics.mass)


def physics_for(mode: str, units: str) -> PhysicsConfig | None:
    """The physics of a cell's mode in paper units, air_drag of PhysicsConfig() or of
    PhysicsConfig.quadrotor() (None: kinematic, or the SI regime's own
    PhysicsConfig.delivery)."""
    if mode == "kinematic" or units == "si":
        return None
    return air_drag(PhysicsConfig() if mode == "point" else PhysicsConfig.quadrotor())


def weather_of(cell: dict) -> WeatherConfig:
    return WeatherConfig(intensity=cell["intensity"], altitude=ALTITUDE,
                         gust_rate=float(cell["gust_rate"]), gust_amplitude=GUST_AMPLITUDE,
                         gust_length=GUST_LENGTH, units=cell["units"])


def setup(cell: dict, backend: str = "numpy"):
    """(policy, route, config, mode) of a cell: the scenario's route and config in the
    cell's units, mode, weather and filter (see the module docstring)."""
    preset = mjc.scenario(cell["where"])
    body = "point" if cell["mode"] == "kinematic" else cell["mode"]
    si = cell["units"] == "si"
    base = si_config(preset.config, body) if si else preset.config
    route = preset.route
    if si and isinstance(route, str) and route in LAYOUTS:
        route = scaled_network(network(route), DELIVERY_SCALE)
    if (physics := physics_for(cell["mode"], cell["units"])) is not None:
        base = replace(base, physics=physics)
    if cell["policy"] == "scripted":
        gains = ScriptedGains(separation=ScriptedGains().separation * DELIVERY_SCALE) if si \
            else ScriptedGains()
        policy = mjc.ScriptedPolicy(base, gains)
    else:
        policy = mjc.load_policy(shipped.existing(cell["policy"]))
        if si:
            policy = SIPolicy(policy, preset.config)
    config = replace(env_config_for(policy, base), backend=backend, weather=weather_of(cell))
    if cell["safety"] != "none":
        margin = SafetyConfig().margin * (DELIVERY_SCALE if si else 1.0)
        config = replace(config, safety=SafetyConfig(mode=cell["safety"], margin=margin))
    mode = "kinematic" if cell["mode"] == "kinematic" else "physics"
    return policy, route, config, mode


def run(cell: dict, backend: str = "numpy") -> dict:
    """One cell's row (KEY and RESULTS, with the 95% intervals)."""
    policy, route, config, mode = setup(cell, backend)
    start = time.perf_counter()
    result = mjc.evaluate(policy, route, cell["num_uavs"], cell["episodes"], mode,
                          cell["seed"], True, config=config, num_worlds=cell["episodes"],
                          name=cell["policy"], progress=False)
    d = result.as_dict()
    row = {**cell, **{k: d[k] for k in RESULTS if k in d},
           "violation_rate": result.collision_rate + result.obstacle_rate + result.breach_rate,
           "seconds": round(time.perf_counter() - start, 1)}
    return safety_runs.with_intervals(row)


def measure(todo: list[dict], table: Path, backend: str) -> list[dict]:
    """The rows of `table` with the cells of `todo` not in it run and appended (the CSV
    rewritten as each finishes), under a progress bar."""
    rows = list(csv.DictReader(table.open())) if table.exists() else []
    done = {key(r) for r in rows}
    todo = [c for c in todo if key(c) not in done]
    with tqdm(todo, desc="weather cells", unit="cell") as bar:
        for cell in bar:
            bar.set_postfix_str(" ".join(str(cell[k]) for k in KEY[:7]))
            row = run(cell, backend)
            bar.write(" ".join(f"{c}={row[c]}" for c in (*KEY[:7], "arrival_rate",
                                                         "violation_rate", "seconds")))
            rows.append(row)
            with table.open("w", newline="") as f:
                writer = csv.DictWriter(f, fieldnames=COLUMNS)
                writer.writeheader()
                writer.writerows({c: r[c] for c in COLUMNS} for r in rows)
    return rows


def figure_rows(rows: list[dict]) -> list[dict]:
    """The CSV's rows as numbers (rows read back and rows just run alike), each labelled
    by place and policy."""
    rates = COLUMNS[len(KEY) + len(RESULTS):]
    return [{**r, "label": f"{r['where']}: {r['policy']}", "num_uavs": int(r["num_uavs"]),
             "episodes": int(r["episodes"]), "seed": int(r["seed"]),
             "gust_rate": float(r["gust_rate"]),
             **{k: float(r[k]) for k in safety_runs.RATES + rates}} for r in rows]


def weather_label(intensity: str, gust_rate: float) -> str:
    return intensity if gust_rate == 0 else f"gusts {gust_rate:g}/s"


def markdown(rows: list[dict]) -> str:
    """Arrival and violations per UAV against the weather: a table per place, mode and
    units, a row per policy and filter."""
    runs = sorted({(r["where"], r["mode"], r["episodes"], r["seed"]) for r in rows})
    lines = ["Weather robustness (mjcorridor weather): per-UAV rates over N x episodes UAVs, "
             "in brackets the 95% Wilson interval; violations = collision + obstacle-hit + "
             f"breach rate. Turbulence without gusts; gusts of {GUST_AMPLITUDE:g} m/s over "
             f"{GUST_LENGTH:g} m without turbulence; altitude {ALTITUDE:g} m (the corridors' "
             "height in SI, in both regimes). A place's cells share its seed. A table "
             "without gust columns flew no gusts. Episodes per cell: "
             + "; ".join(f"{w} {m} {e} (seed {s})" for w, m, e, s in runs) + ".", ""]
    groups = list(dict.fromkeys((r["where"], r["mode"], r["units"], r["num_uavs"])
                                for r in rows))
    for where, mode, units, n in groups:
        mine = [r for r in rows if (r["where"], r["mode"], r["units"], r["num_uavs"])
                == (where, mode, units, n)]
        axis = weather_order(mine)
        labels = list(dict.fromkeys(filter_figure.policy_name(r, "policy") for r in mine))
        for title, rate in (("arrival", "arrival_rate"), ("violations per UAV",
                                                           "violation_rate")):
            lines += [f"### {where}, N = {n}, {mode}, {units} units: {title}", "",
                      "| policy \\ weather | " + " | ".join(weather_label(*w) for w in axis)
                      + " |", "|---|" + "---|" * len(axis)]
            for label in labels:
                cell = {(r["intensity"], r["gust_rate"]): r for r in mine
                        if filter_figure.policy_name(r, "policy") == label}
                lines.append(f"| {label} | " + " | ".join(
                    filter_figure.ci(cell[w], rate) if w in cell else "-" for w in axis)
                    + " |")
            lines.append("")
    return "\n".join(lines)


def weather_order(rows: list[dict]) -> list[tuple[str, float]]:
    """The rows' (intensity, gust rate) in the figure's order: the intensities, then the
    gust rates."""
    return sorted({(r["intensity"], r["gust_rate"]) for r in rows},
                  key=lambda w: (w[1], INTENSITIES.index(w[0])))


MODE_TITLES = {"kinematic": "kinematic", "point": "physics, point bodies",
               "quadrotor": "physics, quadrotors"}


def plot(rows: list[dict], path: Path) -> None:
    """A column per mode and a pair of rows (arrival, violations) per units: each rate
    against the weather of the panel (the intensities, then the gust rates), a colour per
    place and policy, a line style per filter (filter_figure.STYLES), the 95% intervals as
    bars; the turbulence and the gust axes are not joined."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    modes = [m for m in MODES if any(r["mode"] == m for r in rows)]
    units = [u for u in UNITS if any(r["units"] == u for r in rows)]
    labels = list(dict.fromkeys(r["label"] for r in rows))
    fig, axes = plt.subplots(2 * len(units), len(modes), squeeze=False,
                             figsize=(4.6 * len(modes), 3.2 * 2 * len(units) + 1.1))
    for column, mode in enumerate(modes):
        for u, unit in enumerate(units):
            panel_rows = [r for r in rows if (r["mode"], r["units"]) == (mode, unit)]
            x = {w: k for k, w in enumerate(weather_order(panel_rows))}
            for (rate, name), ax in zip(filter_figure.RATES, axes[2 * u:2 * u + 2, column],
                                        strict=True):
                ax.set_title(f"{MODE_TITLES[mode]}, {unit} units", fontsize=9)
                ax.set(ylabel=name.split(" (")[0], ylim=(-0.03, 1.03))
                ax.grid(alpha=0.3)
                if not panel_rows:
                    continue
                for k, label in enumerate(labels):
                    for safety, style in filter_figure.STYLES:
                        mine = sorted((r for r in panel_rows
                                       if (r["label"], r["safety"]) == (label, safety)
                                       and not math.isnan(r[rate])),
                                      key=lambda r: x[(r["intensity"], r["gust_rate"])])
                        for gusts in (False, True):   # the turbulence axis, the gust axis
                            line = [r for r in mine if (r["gust_rate"] > 0) == gusts]
                            if not line:
                                continue
                            y = np.array([r[rate] for r in line])
                            err = np.array([[v - r[f"{rate}_low"], r[f"{rate}_high"] - v]
                                            for v, r in zip(y, line, strict=True)]).T
                            ax.errorbar([x[(r["intensity"], r["gust_rate"])] for r in line],
                                        y, yerr=err, fmt=style, ms=4, capsize=3,
                                        color=f"C{k}",
                                        label=filter_figure.policy_name(line[0], "label"))
                ax.set_xticks(range(len(x)), [weather_label(*w).replace(" ", "\n", 1) for w in x],
                              fontsize=8)
    named = {}
    for ax in axes.flat:
        for handle, name in zip(*ax.get_legend_handles_labels(), strict=True):
            named.setdefault(name, handle)
    fig.legend(named.values(), named.keys(), loc="lower center", ncol=min(4, len(modes) + 1),
               fontsize=8)
    fig.tight_layout(rect=(0, 1.1 / fig.get_figheight() + 0.01, 1, 1))
    fig.savefig(path, dpi=100)
    plt.close(fig)


def write(rows: list[dict], out: Path) -> None:
    """OUT/robustness.md and OUT/robustness.png from the CSV's rows."""
    figure = figure_rows(rows)
    (out / "robustness.md").write_text(markdown(figure) + "\n")
    plot(figure, out / "robustness.png")


def main(argv: list[str] | None = None) -> Path:
    p = cli.ArgumentParser(prog="mjcorridor weather", description=__doc__)
    p.add_argument("--where", nargs="+", choices=sorted(PLACES), default=list(PLACES),
                   help="the places (scenarios)")
    p.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES),
                   help="kinematic mode, physics with point bodies, physics with quadrotors")
    p.add_argument("--units", nargs="+", choices=UNITS, default=list(UNITS),
                   help="the paper's units or the SI delivery regime")
    p.add_argument("--intensities", nargs="+", choices=INTENSITIES, default=list(INTENSITIES),
                   help="Dryden turbulence intensities (without gusts)")
    p.add_argument("--gust-rates", nargs="*", type=cli.non_negative_float,
                   default=[0.02, 0.05], metavar="RATE",
                   help=f"gust onsets per second (without turbulence; {GUST_AMPLITUDE:g} m/s "
                        f"over {GUST_LENGTH:g} m); none given: no gust axis")
    p.add_argument("--policies", nargs="+", choices=["scripted", *PLACES.values()],
                   default=None, help="run only the cells of these policies (default: all)")
    p.add_argument("--safety", nargs="+", choices=SAFETY_MODES, default=["none", "cbf"],
                   help="the safety filter modes of each policy")
    p.add_argument("--episodes", type=cli.positive_int, default=30, help="episodes per cell")
    p.add_argument("--uavs", type=cli.positive_int, default=36, help="UAVs per world (N)")
    add_backend_option(p)
    p.add_argument("--out", type=Path, default=Path("results") / "weather",
                   help="output folder (the tables and plot show every cell in it)")
    args = p.parse_args(argv)
    backend = chosen_backend(p, args.backend)
    todo = cells(list(dict.fromkeys(args.where)), list(dict.fromkeys(args.modes)),
                 list(dict.fromkeys(args.units)),
                 weather_axis(list(dict.fromkeys(args.intensities)), args.gust_rates),
                 args.episodes, args.uavs, list(dict.fromkeys(args.safety)), args.policies)
    if not todo:
        p.error("--where and --policies leave no cell (the policies: "
                + "; ".join(f"{w}: scripted, {c}" for w, c in PLACES.items()) + ")")
    if args.out.exists() and not args.out.is_dir():
        p.error(f"--out {args.out} is a file, not a folder")
    args.out.mkdir(parents=True, exist_ok=True)
    write(measure(todo, args.out / "robustness.csv", backend), args.out)
    print((args.out / "robustness.md").read_text())
    return args.out
