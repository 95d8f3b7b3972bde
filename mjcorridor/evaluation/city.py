"""The net-city figure: arrival and violations at N = 40, 60, 100 airborne on the city
network, each policy with and without the safety filter (docs/design.md section 13).

    mjcorridor net-city --episodes 2 --chunk 1 --horizon 500 --warmup 200 --cooldown 200
    mjcorridor net-city --out results/net-city          # 300 episodes per cell

The scenario is ``net-city`` (mjcorridor.scenarios: 29 corridors on two layers, 4 origins
-> 3 destinations, 12 static + 6 mobile obstacles, typed tokens, a budget of 10), never
trained on. An episode is one world flying continuous flow for --horizon steps: Poisson
departures at the same rate from every origin (TrafficConfig(schedule="poisson",
continuous=True)). *N airborne* sets that rate: a flight from origin o takes its free-flight
time T_o (the mean centreline length of o's paths over v_max; a slot keeps its origin and
cycles through its origin's paths), so at a rate of lambda per origin about lambda * sum(T_o)
fly at once (Little's law); lambda = N / sum(T_o). The rate does not depend on the policy
(the same demand for every one); the tables give the airborne count measured (UAVs flying
per step in the measured window), above N where flights are slower than free flight. Slots
per world: SLOT_FACTOR times each origin's expected count in the air, for every origin
(slot_bound says whether they ever ran out).

Measured: the flights scheduled in [--warmup, horizon - --cooldown). Per flight, its
arrival, and its *violation*: a collision, a breach or an obstacle hit (safety_metrics.
VIOLATIONS); also timeouts and the flights unfinished at the horizon. Each cell shows its
95% Wilson intervals over its measured flights (intervals.py). With ``cbf`` every policy
flies through EnvConfig.safety = SafetyConfig(mode="cbf") (docs/safety.md): the share of
UAV-steps the filter changed and of those it found infeasible are shown.

Policies: the scripted baseline, the shipped TransRL-networks and TransRL-G where their
files exist, and --policy LABEL=PATH (any checkpoint); a policy whose observation layout
does not fit net-city is skipped with a note. Every --chunk worlds of a (policy, filter, N)
cell are one file OUT/cells/KEY.json, written as it is done; a rerun skips the files there
and recomputes those whose policy file or scenario changed (cells.py), so a long run
resumes. Written from the files of the cells asked for: OUT/net-city.csv, .md and .png.
"""

from __future__ import annotations

import csv
import math
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

import numpy as np

from mjcorridor import cli, shipped
from mjcorridor.evaluation import cells, intervals
from mjcorridor.evaluation.arrival import fitting_models, policy_arg, with_policies
from mjcorridor.evaluation.capacity import add_backend_option, chosen_backend, fly_flow
from mjcorridor.evaluation.filter_figure import ci, plot, policy_name

SCENARIO = "net-city"
AIRBORNE = (40, 60, 100)
FILTERS = ("none", "cbf")
EPISODES = 300
CHUNK = 10
HORIZON, WARMUP, COOLDOWN = 700, 250, 250
"""Default steps per world, unmeasured warm-up and cool-down: the slowest free flight (B to
destination 2 through the diamond) takes 156 steps."""
SLOT_FACTOR = 2.0
MODELS = {"scripted": "scripted", "TransRL-networks": "transrl-networks",
          "TransRL-G": "transrl-g"}
"""The default rows: label -> 'scripted' or a shipped policy's name (those shipped)."""
COUNTS = ("measured", "arrived", "collided", "breached", "obstacle", "timeout", "unfinished",
          "slot_bound", "travel_sum", "airborne_sum", "window_steps", "uav_steps", "changed",
          "infeasible")
"""What a cell file counts; a figure row sums them over its chunks."""


@dataclass(frozen=True)
class Cell:
    """Chunk `chunk` (`worlds` worlds) of policy `model` at `airborne` UAVs, filter `safety`."""

    model: str
    airborne: int
    safety: str
    chunk: int
    worlds: int
    horizon: int
    warmup: int
    cooldown: int
    seed: int
    fingerprint: str = ""   # of the policy file and the scenario: not in the key

    @property
    def key(self) -> str:
        return (f"city_{self.model}_n{self.airborne}_{self.safety}_h{self.horizon}-"
                f"{self.warmup}-{self.cooldown}_w{self.worlds}_s{self.seed}_c{self.chunk}")

    @property
    def group(self) -> tuple:
        """The figure row this chunk belongs to."""
        return (self.model, self.safety, self.airborne, self.horizon, self.warmup,
                self.cooldown, self.seed)


def free_flight_times(network, v_max: float) -> np.ndarray:
    """(O,) per origin: the mean over its paths of centreline length / v_max (steps)."""
    out = []
    for o in range(len(network.origins)):
        lengths = [sum(network.corridors[k].centerline_length for k in p.corridors)
                   for p in network.paths if p.origin == o]
        out.append(np.mean(lengths) / v_max)
    return np.array(out)


def inflow_for(airborne: int, network, v_max: float) -> float:
    """Departures per step from each origin that keep about `airborne` UAVs in the air at
    free flight: airborne / sum over origins of T_o."""
    return airborne / float(free_flight_times(network, v_max).sum())


def slots_for(airborne: int, network, v_max: float) -> int:
    """Slots per world: SLOT_FACTOR times the most any origin has in the air at free flight,
    rounded up, for each origin, plus one each."""
    times = free_flight_times(network, v_max)
    rate = inflow_for(airborne, network, v_max)
    return len(times) * (math.ceil(SLOT_FACTOR * rate * times.max()) + 1)


def flight_config(base, rate: float, horizon: int, safety: str):
    """`base` (an EnvConfig) with Poisson continuous flow at `rate` per origin for
    `horizon` steps and the safety filter `safety`."""
    from mjcorridor.config import SafetyConfig, TrafficConfig

    return replace(base, traffic=TrafficConfig(schedule="poisson", rate=rate, continuous=True,
                                               horizon=horizon),
                   safety=SafetyConfig(mode=safety))


def setup(source: str, airborne: int, horizon: int, safety: str):
    """(policy, EnvConfig, per-origin rate, slots) of a cell; ValueError where a trained
    policy's observation layout does not fit net-city."""
    import mjcorridor as mjc
    from mjcorridor.networks import network
    from mjcorridor.policies import env_config_for

    config = mjc.scenario(SCENARIO).config
    policy = None if source == "scripted" else mjc.load_policy(source)
    if policy is not None:
        config = env_config_for(policy, config)
    net, v_max = network(SCENARIO), config.limits.v_max
    rate = inflow_for(airborne, net, v_max)
    config = flight_config(config, rate, horizon, safety)
    return (policy or mjc.ScriptedPolicy(config), config, rate,
            slots_for(airborne, net, v_max))


def chunk_seed(seed: int, chunk: int) -> int:
    """The reset seed of chunk `chunk`: the same worlds for every policy, filter and N."""
    return int(np.random.SeedSequence([seed, chunk]).generate_state(1)[0])


def run_cell(cell: Cell, source: str, backend: str = "numpy") -> dict:
    """Fly one chunk (in a worker process); its row: the cell, rate, slots and COUNTS."""
    import torch

    import mjcorridor as mjc

    torch.set_num_threads(1)
    policy, config, rate, slots = setup(source, cell.airborne, cell.horizon, cell.safety)
    batch = mjc.CorridorBatch(cell.worlds, slots, SCENARIO, config=config, test=True,
                              backend=backend)
    flow, metrics = fly_flow(policy, batch, chunk_seed(cell.seed, cell.chunk), cell.horizon,
                             cell.warmup, cell.cooldown)
    safety = metrics.safety.result()
    n = flow["measured"]

    def count(name: str) -> int:
        return intervals.count_of(flow[name], n) if n else 0

    arrived = count("arrival_rate")
    return {**asdict(cell), "rate": rate, "slots": slots, "measured": n, "arrived": arrived,
            "collided": count("collision_rate"), "breached": count("breach_rate"),
            "obstacle": count("obstacle_rate"), "timeout": count("timeout_rate"),
            "unfinished": count("unfinished_rate"), "slot_bound": count("slot_bound"),
            "travel_sum": float(flow["mean_travel_time"] * arrived) if arrived else 0.0,
            "airborne_sum": metrics.airborne,
            "window_steps": cell.worlds * (metrics.stop - cell.warmup),
            "uav_steps": int(safety["uav_steps"]), "changed": metrics.safety.changed,
            "infeasible": int(safety["infeasible_steps"]), "min_pair": safety["min_pair"],
            "min_wall": safety["min_wall"], "min_obstacle": safety["min_obstacle"]}


def evaluate_task(fields_: dict, source: str, backend: str = "numpy") -> dict:
    """The Ray task: one chunk, given as plain fields."""
    return run_cell(Cell(**fields_), source, backend)


def plan(models: dict[str, str], airborne: list[int], filters: list[str], episodes: int,
         chunk: int, horizon: int, warmup: int, cooldown: int, seed: int) -> list[Cell]:
    """Every chunk of every (model, filter, N) cell, fingerprinted."""
    from mjcorridor.scenarios import scenario

    sizes = [min(chunk, episodes - start) for start in range(0, episodes, chunk)]
    return [Cell(model, n, safety, c, size, horizon, warmup, cooldown, seed,
                 cells.fingerprint(source, scenario(SCENARIO)))
            for model, source in models.items() for safety in filters for n in airborne
            for c, size in enumerate(sizes)]


# ---------------------------------------------------------------------- the figure
def summarise(rows: list[dict]) -> list[dict]:
    """One figure row per (model, filter, N, window, seed): the chunks' counts summed, the
    rates over the measured flights with their 95% Wilson intervals."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault(Cell(**{f.name: r[f.name] for f in fields(Cell)}).group, []).append(r)
    out = []
    for (model, safety, n, horizon, warmup, cooldown, seed), chunk in groups.items():
        total = {k: sum(r[k] for r in chunk) for k in COUNTS}
        m = total["measured"]
        row = {"model": model, "safety": safety, "airborne": n, "episodes": sum(
            r["worlds"] for r in chunk), "horizon": horizon, "warmup": warmup,
            "cooldown": cooldown, "seed": seed, "rate": chunk[0]["rate"],
            "slots": chunk[0]["slots"], "measured": m,
            "airborne_measured": total["airborne_sum"] / total["window_steps"]}
        violations = total["collided"] + total["breached"] + total["obstacle"]
        for name, k in (("arrival_rate", total["arrived"]), ("violation_rate", violations)):
            row[name] = k / m if m else float("nan")
            row[f"{name}_low"], row[f"{name}_high"] = (intervals.wilson(k, m) if m
                                                       else (float("nan"),) * 2)
        for name, key in (("collision_rate", "collided"), ("breach_rate", "breached"),
                          ("obstacle_rate", "obstacle"), ("timeout_rate", "timeout"),
                          ("unfinished_rate", "unfinished"), ("slot_bound", "slot_bound")):
            row[name] = total[key] / m if m else float("nan")
        row["mean_travel_time"] = (total["travel_sum"] / total["arrived"] if total["arrived"]
                                   else float("nan"))
        steps = total["uav_steps"]
        row["intervention_rate"] = total["changed"] / steps if steps else float("nan")
        row["infeasible_rate"] = total["infeasible"] / steps if steps else float("nan")
        for name in ("min_pair", "min_wall", "min_obstacle"):
            row[name] = min(r[name] for r in chunk)
        out.append(row)
    return sorted(out, key=lambda r: (r["model"] != "scripted", r["model"],
                                      r["safety"] != "none", r["safety"], r["airborne"]))


def markdown(rows: list[dict], notes: list[str]) -> str:
    counts = sorted({r["airborne"] for r in rows})
    names = list(dict.fromkeys(policy_name(r) for r in rows))
    windows = sorted({(r["episodes"], r["horizon"], r["warmup"], r["cooldown"], r["seed"])
                      for r in rows})
    lines = ["# net-city: arrival and violations at N airborne", "",
             "Scenario net-city (29 corridors on two layers, 4 origins -> 3 destinations, 12 "
             "static + 6 mobile obstacles), never trained on; continuous flow with Poisson "
             "departures from every origin at lambda = N / sum(T_o) per step (T_o: origin o's "
             "mean free-flight time, centreline / v_max), so about N fly at once at free "
             "flight; 'airborne' is the mean count measured. Per measured flight (scheduled "
             "in [warm-up, horizon - cool-down)): arrival, and violation (a collision, breach "
             "or obstacle hit); in brackets the 95% Wilson interval over the measured flights. "
             "+cbf: flown through the CBF safety filter (SafetyConfig(mode='cbf')). "
             "Deterministic policies. Episodes x horizon / warm-up / cool-down, seed: "
             + "; ".join(f"{e} x {h} / {w} / {c}, seed {s}" for e, h, w, c, s in windows)
             + ".", ""]
    lines += [f"- {note}" for note in notes] + ([""] if notes else [])
    for title, rate in (("Arrival rate", "arrival_rate"), ("Violation rate", "violation_rate")):
        lines += [f"## {title}", "", "| policy \\ N | " + " | ".join(map(str, counts)) + " |",
                  "|---|" + "---|" * len(counts)]
        for label in names:
            cell = {r["airborne"]: r for r in rows if policy_name(r) == label}
            lines.append(f"| {label} | " + " | ".join(
                ci(cell[n], rate) if n in cell else "-" for n in counts) + " |")
        lines.append("")
    lines += ["## Every cell", "",
              "| policy | N | lambda / origin | slots | episodes | flights | airborne | arrival "
              "| violation | collision | breach | obstacle | timeout | unfinished | slot-bound "
              "| travel | intervened | infeasible | min pair / wall / obstacle |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        seps = " / ".join("-" if math.isinf(r[k]) else f"{r[k]:.3f}"
                          for k in ("min_pair", "min_wall", "min_obstacle"))
        lines.append(
            f"| {policy_name(r)} | {r['airborne']} | {r['rate']:.4f} | {r['slots']} | "
            f"{r['episodes']} "
            f"| {r['measured']} | {r['airborne_measured']:.1f} | {ci(r, 'arrival_rate')} | "
            f"{ci(r, 'violation_rate')} | {r['collision_rate']:.4f} | {r['breach_rate']:.4f} | "
            f"{r['obstacle_rate']:.4f} | {r['timeout_rate']:.4f} | {r['unfinished_rate']:.4f} "
            f"| {r['slot_bound']:.3f} | {r['mean_travel_time']:.1f} | "
            f"{r['intervention_rate']:.4f} | {r['infeasible_rate']:.4f} | {seps} |")
    return "\n".join(lines) + "\n"


CSV_FIELDS = ("model", "safety", "airborne", "rate", "slots", "episodes", "horizon", "warmup",
              "cooldown", "seed", "measured", "airborne_measured", "arrival_rate",
              "arrival_rate_low", "arrival_rate_high", "violation_rate", "violation_rate_low",
              "violation_rate_high", "collision_rate", "breach_rate", "obstacle_rate",
              "timeout_rate", "unfinished_rate", "slot_bound", "mean_travel_time",
              "intervention_rate", "infeasible_rate", "min_pair", "min_wall", "min_obstacle")


def write_figure(rows: list[dict], out: Path, notes: list[str]) -> None:
    """OUT/net-city.csv, .md and .png from the cell files' rows."""
    summary = summarise(rows)
    with (out / "net-city.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CSV_FIELDS)
        w.writeheader()
        w.writerows({k: r[k] for k in CSV_FIELDS} for r in summary)
    (out / "net-city.md").write_text(markdown(summary, notes))
    plot(summary, out / "net-city.png", "airborne", SCENARIO,
         "N airborne (inflow sized for it)")


# ---------------------------------------------------------------------- main
def default_models(policy_dir: Path) -> dict[str, str]:
    """MODELS, those whose file is in `policy_dir` (the scripted baseline always)."""
    return {label: source if source == "scripted" else str(policy_dir / f"{source}.pt")
            for label, source in MODELS.items()
            if source == "scripted" or (policy_dir / f"{source}.pt").is_file()}


def main(argv: list[str] | None = None) -> Path:
    from mjcorridor.config import SAFETY_MODES

    parser = cli.ArgumentParser(prog="mjcorridor net-city", description=__doc__)
    parser.add_argument("--airborne", nargs="+", type=cli.positive_int, default=list(AIRBORNE),
                        help="the N airborne to size the inflow for")
    parser.add_argument("--filters", nargs="+", choices=SAFETY_MODES, default=list(FILTERS),
                        help="fly each policy without (none) and with each safety filter")
    parser.add_argument("--models", nargs="+", default=None,
                        help=f"a subset of {', '.join(MODELS)} (default: those shipped)")
    parser.add_argument("--policy", type=policy_arg, action="append", default=[],
                        metavar="LABEL=PATH",
                        help="add the checkpoint PATH (or a shipped policy's name) as a row "
                             "labelled LABEL (repeatable)")
    parser.add_argument("--episodes", type=cli.positive_int, default=EPISODES,
                        help="worlds per cell, each one stream for the horizon")
    parser.add_argument("--chunk", type=cli.positive_int, default=CHUNK,
                        help="worlds per cell file (a unit of work and of resuming)")
    parser.add_argument("--horizon", type=cli.positive_int, default=HORIZON,
                        help="steps each world runs")
    parser.add_argument("--warmup", type=cli.non_negative_int, default=WARMUP,
                        help="flights scheduled before this step are not measured")
    parser.add_argument("--cooldown", type=cli.non_negative_int, default=COOLDOWN,
                        help="nor those scheduled in the last this many steps")
    parser.add_argument("--seed", type=int, default=0, help="evaluation seed of every cell")
    add_backend_option(parser)
    cells.add_parallel_options(parser)
    parser.add_argument("--out", type=Path, default=Path("out") / "net-city",
                        help="output folder (the shipped figure: --out results/net-city)")
    args = parser.parse_args(argv)
    if args.warmup + args.cooldown >= args.horizon:
        parser.error(f"--warmup ({args.warmup}) and --cooldown ({args.cooldown}) must leave "
                     f"part of --horizon ({args.horizon}) to measure")
    args.backend = chosen_backend(parser, args.backend)
    found = default_models(shipped.policy_dir())
    if args.models:
        unknown = [m for m in args.models if m not in found]
        if unknown:
            parser.error(f"--models {unknown[0]}: not found (have: {', '.join(found)})")
        found = {m: found[m] for m in args.models}
    try:
        models = with_policies(found, args.policy)
    except ValueError as err:
        parser.error(str(err))
    if args.ray is not None:
        from mjcorridor.evaluation import ray_backend  # noqa: F401  (no Ray: one error line, before any work)
    models, notes = fitting_models(models, [SCENARIO], figure=SCENARIO)
    for note in notes:
        print(note)
    planned = plan(models, args.airborne, args.filters, args.episodes, args.chunk,
                   args.horizon, args.warmup, args.cooldown, args.seed)
    done = {r["key"]: r for r in cells.load_cells(args.out) if "key" in r}
    todo = [c for c in planned if c.key not in done or cells.stale(done[c.key], c.fingerprint)]
    print(f"{len(planned)} cell files, {len(planned) - len(todo)} already done, {len(todo)} to "
          f"run on {args.workers} workers ({args.backend} step)")
    by_key = {c.key: c for c in todo}

    def save(key: str, row: dict) -> None:
        cells.write_cell(args.out, key, {"key": key, **row})

    error = None
    if todo and args.ray is None:
        cells.run_local(run_cell, {c.key: (c, models[c.model], args.backend) for c in todo},
                        save, args.workers)
    elif todo:
        error = cells.run_ray(evaluate_task, {c.key: (asdict(c), models[c.model],
                                                      args.backend) for c in todo},
                              save, args.workers, args.ray)
    current = {c.key for c in planned}
    rows = [r for r in cells.load_cells(args.out) if r.get("key") in current]
    write_figure(rows, args.out, notes)
    print(f"tables and plot in {args.out}/ ({len(by_key)} cell files run)")
    if error:
        raise SystemExit(error)
    return args.out
