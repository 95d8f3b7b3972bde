"""The capacity of a corridor: throughput and loss against inflow, and the largest inflow
that a policy flies safely through it (docs/design.md section 14).

    python -m eval.capacity --routes cttc --policies scripted assets/policies/transrl-4.pt
    python -m eval.capacity --routes cttc htransrl-l21 cttcttcttc --out results/capacity

For every policy and route, continuous flow (poisson departures at an inflow of R per step,
TrafficConfig(continuous=True)) runs in --worlds worlds for --horizon steps each, at every
inflow of --rates. The flights scheduled in [--warmup, horizon - --cooldown) are measured
(mjcorridor.evaluate.FlowResult: the warm-up skips the empty corridor of the first steps,
the cool-down gives the last measured flights time to land). An inflow *passes* when at
least --target of the measured flights arrive and their mean delay at the entry is at most
--max-delay steps (the queue of departures stays bounded: the corridor takes that inflow).

The grid (default 0.1 to 8 per step, below CEILING, the 9.5 departures per step the entry
disc can launch) is walked upwards and stops --beyond failing rates after the first, so a
policy keeps being tested until it fails. The capacity is the largest inflow that passes:
the grid gives the first rate that fails and the grid rate below it (every rate up to it
passes), then bisection halves that bracket until it is at most --resolution departures
per step wide; the capacity is the bracket's lower end, within --resolution of the
threshold (this assumes that loss rises with inflow; every cell uses the same --seed, so
the rates are compared on paired draws). A policy that passes at every rate of the grid gets ">= the
largest"; one that fails at every rate, "< resolution" once bisection has come down to it.

Slots: each world has --uavs slots (N; recycled into new flights as flights end). The
default, auto, sizes them to the inflow: ceil(1.5 x R x 16 x corridors) + 8, about one and
a half times the flights in the air; the results' slot_bound column (flights that waited
for a free slot) says whether that was enough (0: the slots did not limit the flow).

--safety cbf|rta flies every policy through that safety filter (EnvConfig.safety,
docs/safety.md); its cells and rows are named POLICY+cbf (POLICY+rta), so a folder can hold
a policy with and without it. Every cell also keeps the safety metrics of its UAV-steps
from the warm-up on (mjcorridor.evaluation.safety_metrics): the intervention rate (share
whose action the filter changed by more than 1e-6 a_max; 0 without one), the mean
correction, the infeasible steps, and the smallest pair, wall and obstacle separations
after a step. --backend numba (the default when numba is installed) steps the worlds with
the compiled cell lists, O(N) per world (docs/design.md section 16): the same cells as
numpy, several times faster at a few hundred slots.

A route is corridor letters (cttc, cttcttcttc), a corridor count or a scenario name
(htransrl-l21: its route, obstacles and observation; a trained policy whose observation
layout does not fit a scenario is skipped with a note). Letters and counts are the route
alone, without obstacles, flown with each policy's own observation settings (a policy
trained with obstacles keeps its token types and budget there). A policy is 'scripted' or a
checkpoint path, labelled by its file name.

Each evaluation is a cell, written as OUT/cells/KEY.json the moment it is done; a rerun
skips the cells already there and the bisection replays the same midpoints, so an
interrupted sweep resumes; a cell whose policy file or scenario changed since it was
written (each row keeps a fingerprint of them) is not used, and is computed again. Cells run
in worker processes, or with --ray [ADDRESS] as Ray tasks (ray_backend.py). Written
from all cells: OUT/capacity.csv (every cell), OUT/capacities.csv (one row per policy and
route), OUT/capacity.md and OUT/capacity.png (throughput and loss against inflow per route,
the capacities marked), of every policy and route whose sweep the folder's cells complete
(those of earlier sweeps into it too).
"""

from __future__ import annotations

import argparse
import csv
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, replace
from pathlib import Path

from mjcorridor import cli, shipped
from mjcorridor.config import SAFETY_MODES
from mjcorridor.evaluation import cells, intervals

RATES = (0.1, 0.2, 0.4, 0.6, 0.8, 1.0, 1.3, 1.6, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0)
"""Default inflow grid (departures per step per world): walked upwards until --beyond rates
fail, so a policy keeps being tested until it fails; past 8 per step the entry disc cannot
launch the flights (see CEILING)."""
CEILING = 9.5
"""Departures per step the entry disc can launch at most (test-mode defaults): 19 spawn
points, each clear again only once its last UAV, starting at rest at a_max = 0.3, is
d_safe + a_max dt^2 / 2 = 0.55 away (2 steps)."""
SLOTS_PER_CORRIDOR = 16
"""Steps a flight spends per corridor, rounded up (test-mode cttc: 54 steps for 4)."""
COLUMNS = ("arrival_rate", "loss_rate", "collision_rate", "breach_rate", "obstacle_rate",
           "timeout_rate", "unfinished_rate", "achieved_inflow", "throughput", "mean_delay",
           "p95_delay", "slot_bound", "mean_travel_time", "measured")
"""The FlowResult fields a cell keeps."""
SAFETY_COLUMNS = ("intervention_rate", "mean_correction", "infeasible_steps",
                  "infeasible_rate", "recovering_rate", "uav_steps", "min_pair", "min_wall",
                  "min_obstacle")
"""The safety metrics a cell keeps (evaluation.safety_metrics, from the warm-up on)."""


@dataclass(frozen=True)
class Cell:
    """One evaluation: `policy` (label) from `source` on `route` at inflow `rate`."""

    policy: str
    source: str
    route: str
    rate: float
    worlds: int
    horizon: int
    warmup: int
    cooldown: int
    uavs: int
    seed: int
    fingerprint: str = ""  # of the policy file and the scenario (or route): not in key
    safety: str = "none"   # the safety filter's mode (SafetyConfig.mode)

    @property
    def key(self) -> str:
        return (f"{self.policy}_{self.route}_r{self.rate:.6f}_n{self.uavs}_w{self.worlds}"
                f"_h{self.horizon}-{self.warmup}-{self.cooldown}_s{self.seed}")


@dataclass(frozen=True)
class Settings:
    """What every cell of a sweep shares (the options of the command line)."""

    worlds: int
    horizon: int
    warmup: int
    cooldown: int
    uavs: int | None           # None: auto
    seed: int
    target: float
    max_delay: float
    resolution: float
    beyond: int = 2
    safety: str = "none"

    def cell(self, policy: str, source: str, route: str, rate: float) -> Cell:
        return Cell(policy, source, route, round(rate, 6), self.worlds, self.horizon,
                    self.warmup, self.cooldown, self.uavs or auto_slots(rate, route),
                    self.seed, pair_fingerprint(source, route), self.safety)

    def passes(self, row: Mapping) -> bool:
        """At least `target` of the measured flights arrived and their mean delay is at most
        max_delay (NaN, no flight departed: fails)."""
        return row["arrival_rate"] >= self.target and row["mean_delay"] <= self.max_delay


# ---------------------------------------------------------------------- what runs
def corridor_count(route: str) -> int:
    """Corridors of a route spec or scenario name."""
    import numpy as np

    from mjcorridor.routes import parse_spec
    from mjcorridor.scenarios import SCENARIOS
    spec = SCENARIOS[route].route if route in SCENARIOS else route
    spec = int(spec) if str(spec).isdigit() else spec
    return len(parse_spec(spec, np.random.default_rng(0)))


def auto_slots(rate: float, route: str) -> int:
    """Slots per world for an inflow: 1.5 times the flights in the air, plus 8."""
    return math.ceil(1.5 * rate * SLOTS_PER_CORRIDOR * corridor_count(route)) + 8


def pair_fingerprint(source: str, route: str) -> str:
    """The fingerprint of a policy file and of the scenario (or, for letters and counts, the
    route and the default env config) its cells fly in."""
    from mjcorridor.config import EnvConfig
    from mjcorridor.scenarios import SCENARIOS

    return cells.fingerprint(source, SCENARIOS[route] if route in SCENARIOS else route,
                             EnvConfig())


def current_rows(rows: list[dict], pairs: list[tuple[str, str]]
                 ) -> tuple[list[dict], int, int]:
    """The rows not made stale by a changed policy file or scenario (of the pairs swept;
    others are kept as they are), how many were stale and how many of those kept carry no
    fingerprint."""
    prints = {(label(source, safety), route): pair_fingerprint(source, route)
              for source, route in pairs for safety in SAFETY_MODES}
    kept = [r for r in rows if not ((r["policy"], r["route"]) in prints and cells.stale(
        r, prints[(r["policy"], r["route"])]))]
    unmarked = sum((r["policy"], r["route"]) in prints and "fingerprint" not in r for r in kept)
    return kept, len(rows) - len(kept), unmarked


def label(source: str, safety: str = "none") -> str:
    """How the tables name a policy: 'scripted' or the file's stem, '+cbf' / '+rta' added
    when it flies through a safety filter (so both can share an output folder)."""
    name = "scripted" if source == "scripted" else Path(source).stem
    return name if safety == "none" else f"{name}+{safety}"


def flow_setup(source: str, route: str, rate: float, horizon: int, safety: str = "none"):
    """(policy, route spec, EnvConfig, test mode) of a cell, with poisson continuous flow
    and the safety filter `safety` (SafetyConfig.mode): a scenario's env config, or for
    route letters and counts the route alone (no obstacles: the defaults, with a trained
    policy's own observation settings)."""
    import mjcorridor as mjc
    from mjcorridor.policies import env_config_for
    from mjcorridor.scenarios import SCENARIOS

    policy = None if source == "scripted" else mjc.load_policy(source)
    if route in SCENARIOS:
        preset = SCENARIOS[route]
        spec, config, test = preset.route, preset.config, preset.test
    else:
        spec, test = (int(route) if route.isdigit() else route), True
        trained = getattr(policy, "env_config", None)
        config = (mjc.EnvConfig() if trained is None
                  else replace(mjc.EnvConfig(), observation=trained.observation))
    config = env_config_for(policy, config) if policy is not None else config
    config = replace(config, traffic=mjc.TrafficConfig(schedule="poisson", rate=rate,
                                                       continuous=True, horizon=horizon),
                     safety=mjc.SafetyConfig(mode=safety))
    return policy or mjc.ScriptedPolicy(config), spec, config, test


class WindowMetrics:
    """SafetyMetrics of the steps from `warmup` on, and the UAV-steps flown in the measured
    window [warmup, stop) (``airborne``): what a cell of continuous flow counts, updated
    like a SafetyMetrics (``evaluate.run_episodes(..., metrics)``)."""

    def __init__(self, batch, warmup: int, stop: int) -> None:
        from mjcorridor.evaluation.safety_metrics import SafetyMetrics

        self.safety = SafetyMetrics(batch)
        self.warmup, self.stop = warmup, stop
        self.step = 0
        self.airborne = 0

    def update(self, batch, info: dict) -> None:
        if self.warmup <= self.step < self.stop:
            self.airborne += int(info["active"].sum())
        self.step += 1
        if self.step > self.warmup:
            self.safety.update(batch, info)


def fly_flow(policy, batch, seed: int, horizon: int, warmup: int, cooldown: int
             ) -> tuple[dict, WindowMetrics]:
    """Fly continuous flow in every world of `batch` from reset(seed) to its horizon;
    mjcorridor.evaluate.flow_metrics of the flights scheduled in [warmup, horizon -
    cooldown) and the WindowMetrics of the run."""
    from mjcorridor.evaluate import flow_metrics, run_episodes

    metrics = WindowMetrics(batch, warmup, horizon - cooldown)
    *_, records = run_episodes(policy, batch, seed, metrics)
    return flow_metrics(records, batch.num_worlds, horizon, warmup, cooldown), metrics


def run_cell(cell: Cell, backend: str = "numpy") -> dict:
    """Evaluate one cell (in a worker process) on the step `backend` ("numpy" or "numba":
    the same row); returns its row: the FlowResult columns of mjc.evaluate's run of it
    (the same worlds, seed and flights) and the safety metrics of the UAV-steps from the
    warm-up on."""
    import numpy as np
    import torch

    import mjcorridor as mjc

    torch.set_num_threads(1)
    policy, spec, config, test = flow_setup(cell.source, cell.route, cell.rate, cell.horizon,
                                            cell.safety)
    batch = mjc.CorridorBatch(cell.worlds, cell.uavs, spec, config=config, test=test,
                              backend=backend)
    # evaluate()'s one chunk of `worlds` worlds: seeded from SeedSequence(seed)
    seed = int(np.random.SeedSequence(cell.seed).generate_state(1)[0])
    flow, metrics = fly_flow(policy, batch, seed, cell.horizon, cell.warmup, cell.cooldown)
    safety = metrics.safety.result()
    return {**asdict(cell), **{k: flow[k] for k in COLUMNS},
            **{k: safety[k] for k in SAFETY_COLUMNS}}


def evaluate_task(fields: dict, backend: str = "numpy") -> dict:
    """The Ray task: one cell, given as plain fields."""
    return run_cell(Cell(**fields), backend)


def fitting(pairs: list[tuple[str, str]]) -> tuple[list[tuple[str, str]], list[str]]:
    """The (source, route) pairs whose policy's observation layout fits the route's config,
    and a note for each one skipped; a file that is not a checkpoint raises (NotACheckpoint,
    one line), before any work."""
    from mjcorridor.transrl import NotACheckpoint

    fit, notes = [], []
    for source, route in pairs:
        try:
            flow_setup(source, route, 0.1, 100)
        except NotACheckpoint:
            raise
        except ValueError as err:
            notes.append(f"{label(source)} on {route}: skipped, its observation layout does "
                         f"not fit ({err})")
            continue
        fit.append((source, route))
    return fit, notes


# ---------------------------------------------------------------------- bisection
def grid_walk(grid: tuple[float, ...], known: Mapping[float, bool], beyond: int
              ) -> float | None:
    """The next grid rate to evaluate, in increasing order, or None once the grid is done:
    every rate known, or `beyond` of the known ones failed (higher rates are skipped)."""
    failed = 0
    for rate in (round(r, 6) for r in sorted(grid)):
        if rate not in known:
            return rate
        failed += not known[rate]
        if failed >= beyond:
            return None
    return None


def grid_bracket(passed: Mapping[float, bool]) -> tuple[float, float | None]:
    """(lo, hi) from the grid's results: hi the smallest failing rate, lo the grid rate just
    below it (0 if it is the first); (largest rate, None) if every rate passes."""
    rates = sorted(passed)
    for j, rate in enumerate(rates):
        if not passed[rate]:
            return (rates[j - 1] if j else 0.0), rate
    return rates[-1], None


def midpoint(lo: float, hi: float) -> float:
    return round(0.5 * (lo + hi), 6)


def bisection(lo: float, hi: float, resolution: float, known: Mapping[float, bool]
              ) -> tuple[float, float, float | None]:
    """Bisection of [lo, hi] (lo passes or is 0, hi fails) replayed over the results known
    so far: (lo, hi, the next rate to evaluate), the rate None once hi - lo <= resolution."""
    while hi - lo > resolution + 1e-9:      # (decimal rates: 0.2 - 0.15 > 0.05 in floats)
        mid = midpoint(lo, hi)
        if mid not in known:
            return lo, hi, mid
        lo, hi = (mid, hi) if known[mid] else (lo, mid)
    return lo, hi, None


def settle(known: Mapping[float, bool], grid: tuple[float, ...], settings: Settings
           ) -> tuple[float | None, tuple[float, float | None, bool] | None]:
    """(the next rate to evaluate or None, (lo, hi or None, converged) once the grid is
    walked, else None) of one policy and route from its results `known` (rate: passes)."""
    walked = grid_walk(grid, known, settings.beyond)
    if walked is not None:
        return walked, None
    lo, hi = grid_bracket({rate: ok for rate, ok in known.items()
                           if rate in {round(r, 6) for r in grid}})
    nxt = None
    if hi is not None:
        lo, hi, nxt = bisection(lo, hi, settings.resolution, known)
    return nxt, (lo, hi, nxt is None)


def outcomes(rows: list[dict], settings: Settings) -> dict[tuple[str, str], dict[float, bool]]:
    """{(policy, route): {rate: passes}} of the rows run with `settings`."""
    done: dict[tuple[str, str], dict[float, bool]] = {}
    for r in rows:
        if ((r["worlds"], r["horizon"], r["warmup"], r["cooldown"], r["seed"])
                == (settings.worlds, settings.horizon, settings.warmup, settings.cooldown,
                    settings.seed) and (settings.uavs is None or r["uavs"] == settings.uavs)):
            done.setdefault((r["policy"], r["route"]), {})[round(r["rate"], 6)] = (
                settings.passes(r))
    return done


def capacities(rows: list[dict], pairs: list[tuple[str, str]], settings: Settings,
               grid: tuple[float, ...]) -> tuple[dict, list[Cell]]:
    """From the cells done: {(policy, route): (lo, hi or None, converged)} of the pairs past
    their grid, and the cells to run next: the next grid rate of each pair on its grid
    (grid_walk), else the next midpoint of its bisection."""
    done = outcomes(rows, settings)
    result, todo = {}, []
    for source, route in pairs:
        name = label(source, settings.safety)
        nxt, found = settle(done.get((name, route), {}), grid, settings)
        if found is not None:
            result[(name, route)] = found
        if nxt is not None:
            todo.append(settings.cell(name, source, route, nxt))
    return result, todo


def settled(rows: list[dict], settings: Settings, grid: tuple[float, ...]) -> dict:
    """capacities' first part for every policy and route of `rows` past its grid (those of
    other sweeps into the same folder too: the tables show them all)."""
    found = {}
    for pair, known in outcomes(rows, settings).items():
        result = settle(known, grid, settings)[1]
        if result is not None:
            found[pair] = result
    return found


def partial(rows: list[dict], settings: Settings, found: dict) -> dict:
    """`found` and, for every other policy and route of `rows` (a sweep not finished), the
    bracket of the rates run so far (grid_bracket over them), not converged."""
    out = dict(found)
    for pair, known in outcomes(rows, settings).items():
        if pair not in out:
            out[pair] = (*grid_bracket(known), False)
    return out


# ---------------------------------------------------------------------- outputs
def write_outputs(rows: list[dict], found: dict, settings: Settings, out: Path,
                  notes: list[str]) -> None:
    """capacity.csv, capacities.csv, capacity.md and capacity.png from every cell."""
    keep = {(p, r) for p, r in found}
    rows = sorted((r for r in rows if (r["policy"], r["route"]) in keep),
                  key=lambda r: (r["route"], r["policy"], r["rate"]))
    summary = []
    for (policy, route), (lo, hi, converged) in sorted(found.items(), key=lambda x: x[0][::-1]):
        base = found.get(("scripted", route))
        measured = lo > 0 and hi is not None      # a capacity, not a bound
        ratio = (lo / base[0] if measured and base and base[0] > 0 and base[1] is not None
                 else float("nan"))
        summary.append({"route": route, "policy": policy, "capacity": lo,
                        "first_failing": hi if hi is not None else float("nan"),
                        "converged": converged, "resolution": settings.resolution,
                        "target": settings.target, "max_delay": settings.max_delay,
                        "vs_scripted": ratio})
    with (out / "capacities.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(summary[0]) if summary else ["route"])
        w.writeheader()
        w.writerows(summary)
    write_tables(rows, summary, settings, out, notes)
    plot(rows, summary, out / "capacity.png", settings)


CSV_FIELDS = ("policy", "route", "rate", "uavs", "worlds", "horizon", "warmup", "cooldown",
              "seed", "safety", *COLUMNS, "passes", "arrival_rate_low", "arrival_rate_high",
              *SAFETY_COLUMNS)
"""capacity.csv: every cell, with the 95% Wilson interval of its arrival rate over its
measured flights and its safety metrics (empty in cells written before they were kept)."""


def write_tables(rows: list[dict], summary: list[dict], settings: Settings, out: Path,
                 notes: list[str]) -> None:
    """capacity.csv (every cell) and capacity.md (the capacities, then every cell)."""
    with (out / "capacity.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CSV_FIELDS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({"safety": "none", **r, "passes": settings.passes(r),
                        **(intervals.columns(r, int(r["measured"])) if r["measured"] else {})})
    (out / "capacity.md").write_text(markdown(rows, summary, settings, notes))


def capacity_text(s: dict) -> str:
    """The capacity as read: a value, ">= x" (the grid's top passes) or "< x" (none
    passes down to the resolution); "so far" where the sweep is not finished."""
    if not s.get("converged", True):
        hi = "" if math.isnan(s["first_failing"]) else f", fails at {s['first_failing']:.3g}"
        return f"passes up to {s['capacity']:.3g}{hi} (sweep not finished)"
    if math.isnan(s["first_failing"]):
        return f">= {s['capacity']:.3g} (every rate of the grid passes)"
    if s["capacity"] == 0.0:
        return f"< {s['first_failing']:.3g}"
    return f"{s['capacity']:.3g}"


def markdown(rows: list[dict], summary: list[dict], settings: Settings,
             notes: list[str]) -> str:
    s = settings
    lines = [
        "# Corridor capacity", "",
        f"Poisson inflow R (departures per step), continuous flow: {s.worlds} worlds x "
        f"{s.horizon} steps per cell, flights scheduled in [{s.warmup}, "
        f"{s.horizon - s.cooldown}) measured, seed {s.seed}, "
        + (f"{s.uavs} slots per world" if s.uavs else "slots auto-sized to the inflow")
        + ", deterministic policies, test-mode routes. An inflow passes when at least "
        f"{s.target:g} of the measured flights arrive and their mean delay is at most "
        f"{s.max_delay:g} steps; capacity = the largest passing inflow, by bisection to "
        f"{s.resolution:g} per step. Flights: those measured in a cell; in brackets the 95% "
        "Wilson interval of the arrival rate over them. A policy named +cbf or +rta flew "
        "through that safety filter. Safety, over the UAV-steps from the warm-up on: "
        "intervened (share of them whose action the filter changed by more than 1e-6 a_max), "
        "mean correction (|a_safe - a_nominal|), infeasible (their count), and the "
        "smallest pair, wall and obstacle separations after a step (a pair or an obstacle "
        "nearer than d_safe: a collision or a hit; a wall below 0: outside the corridor).",
        "",
        "## Capacities", "",
        "| route | policy | capacity (per step) | first failing rate | x scripted |",
        "|---|---|---|---|---|"]
    for r in summary:
        ratio = "-" if math.isnan(r["vs_scripted"]) else f"{r['vs_scripted']:.2f}"
        hi = "-" if math.isnan(r["first_failing"]) else f"{r['first_failing']:.3g}"
        lines.append(f"| {r['route']} | {r['policy']} | {capacity_text(r)} | {hi} | {ratio} |")
    lines += [""] + [f"- {note}" for note in notes] + ([""] if notes else [])
    lines += ["## Every cell", "",
              "| route | policy | R | slots | flights | arrival | collision | breach | obstacle "
              "| unfinished | achieved R | throughput /100 | delay mean / p95 | slot-bound | "
              "travel | passes | intervened | correction | infeasible | min pair / wall / "
              "obstacle |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
              "---|"]
    for r in rows:
        lines.append(
            f"| {r['route']} | {r['policy']} | {r['rate']:.4g} | {r['uavs']} | {r['measured']} | "
            f"{intervals.text(r['arrival_rate'], int(r['measured']), 4) or '-'} | "
            f"{r['collision_rate']:.4f} | {r['breach_rate']:.4f} | "
            f"{r['obstacle_rate']:.4f} | {r['unfinished_rate']:.4f} | "
            f"{r['achieved_inflow']:.3f} | {r['throughput']:.1f} | "
            f"{r['mean_delay']:.1f} / {r['p95_delay']:.0f} | {r['slot_bound']:.3f} | "
            f"{r['mean_travel_time']:.1f} | {'yes' if settings.passes(r) else 'no'} | "
            + safety_text(r) + " |")
    return "\n".join(lines) + "\n"


def safety_text(r: Mapping) -> str:
    """A cell's safety columns of capacity.md ('-' for cells written before they were
    kept, and for a separation not measured: inf, none in range; NaN, left out)."""
    if "intervention_rate" not in r:
        return "- | - | - | -"
    seps = " / ".join("-" if not math.isfinite(r[k]) else f"{r[k]:.3f}"
                      for k in ("min_pair", "min_wall", "min_obstacle"))
    return (f"{r['intervention_rate']:.4f} | {r['mean_correction']:.4f} | "
            f"{r['infeasible_steps']} | {seps}")


def plot(rows: list[dict], summary: list[dict], path: Path, settings: Settings) -> None:
    """Per route: throughput and loss (1 - arrival) against inflow, capacities dashed."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    routes = sorted({r["route"] for r in rows})
    if not routes:
        return
    fig, axes = plt.subplots(len(routes), 2, figsize=(10, 3.6 * len(routes)), squeeze=False)
    policies = sorted({r["policy"] for r in rows})
    colour = {p: f"C{k}" for k, p in enumerate(policies)}
    for (flow, loss), route in zip(axes, routes, strict=True):
        top = max(r["rate"] for r in rows if r["route"] == route)
        flow.plot([0, top], [0, 100 * top], color="0.7", lw=1, label="throughput = inflow")
        for policy in policies:
            mine = [r for r in rows if (r["route"], r["policy"]) == (route, policy)]
            if not mine:
                continue
            x = [r["rate"] for r in mine]
            flow.plot(x, [r["throughput"] for r in mine], "o-", ms=3, color=colour[policy],
                      label=policy)
            loss.plot(x, [max(r["loss_rate"], 1e-4) for r in mine], "o-", ms=3,
                      color=colour[policy], label=policy)
            cap = next(s for s in summary if (s["route"], s["policy"]) == (route, policy))
            if cap["capacity"] > 0:
                for ax in (flow, loss):
                    ax.axvline(cap["capacity"], color=colour[policy], ls="--", lw=1)
        loss.axhline(1 - settings.target, color="0.4", ls=":", lw=1,
                     label=f"loss {1 - settings.target:g}")
        flow.set(title=f"{route}: throughput", xlabel="inflow (departures per step)",
                 ylabel="arrivals per 100 steps")
        loss.set(title=f"{route}: loss", xlabel="inflow (departures per step)",
                 ylabel="1 - arrival rate (0 drawn at 1e-4)", yscale="log")
        for ax in (flow, loss):
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ---------------------------------------------------------------------- main
def rate_arg(text: str) -> float:
    value = cli.positive_float(text)
    if value > 50:
        raise argparse.ArgumentTypeError(f"an inflow of {value} per step is far past any "
                                         "corridor (a lane carries v_max / d_safe = 3.75)")
    return value


def uavs_arg(text: str) -> int | None:
    return None if text == "auto" else cli.positive_int(text)


def run_todo(todo: list[Cell], out: Path, workers: int, address: str | None,
             backend: str = "numpy") -> str | None:
    """Run the cells on the step `backend` (processes, or Ray tasks at `address`), writing
    each as it arrives; None, or the one-line error of the Ray cells that failed."""
    def save(key: str, row: dict) -> None:
        cells.write_cell(out, key, row)

    if address is None:
        cells.run_local(run_cell, {c.key: (c, backend) for c in todo}, save, workers)
        return None
    return cells.run_ray(evaluate_task, {c.key: (asdict(c), backend) for c in todo}, save,
                         workers, address)


def default_backend() -> str:
    """numba when it is installed (the compiled cell lists: the same cells, faster), else
    numpy."""
    from mjcorridor.kernels import AVAILABLE
    return "numba" if AVAILABLE else "numpy"


def add_backend_option(parser: argparse.ArgumentParser) -> None:
    """--backend, the step's backend of every cell (read it with chosen_backend)."""
    parser.add_argument("--backend", choices=("numpy", "numba"), default=None,
                        help="the step's backend (the same cells; numba's compiled cell "
                             "lists are O(N) per world, numpy compares all pairs); default "
                             "numba when it is installed, else numpy")


def chosen_backend(parser: argparse.ArgumentParser, backend: str | None) -> str:
    """--backend's value, default_backend() when not given; one that cannot run here (numba
    not installed) is a parser error."""
    from mjcorridor.kernels import require

    backend = backend or default_backend()
    try:
        require(backend)
    except ValueError as err:
        parser.error(f"--backend: {err}")
    return backend


def main(argv: list[str] | None = None) -> dict:
    parser = cli.ArgumentParser(prog="mjcorridor capacity", description=__doc__)
    parser.add_argument("--routes", nargs="+", default=["cttc"],
                        help="route letters, corridor counts or scenario names")
    parser.add_argument("--policies", nargs="+", default=["scripted"],
                        help="'scripted', shipped policy names (transrl-4) and/or checkpoint "
                             "paths")
    parser.add_argument("--rates", nargs="+", type=rate_arg, default=list(RATES),
                        help="the inflow grid, departures per step")
    parser.add_argument("--resolution", type=cli.positive_float, default=0.02,
                        help="bisection stops when the bracket is this narrow (per step)")
    parser.add_argument("--target", type=float, default=0.99,
                        help="arrival rate an inflow must reach to pass")
    parser.add_argument("--max-delay", type=cli.positive_float, default=10.0,
                        help="mean delay (steps) above which the entry queue is taken to "
                             "grow without bound: the inflow fails")
    parser.add_argument("--beyond", type=cli.positive_int, default=2,
                        help="the grid of a policy and route stops after this many failing "
                             "rates (in increasing order: a loss curve a little past the "
                             "capacity, not the whole grid)")
    parser.add_argument("--worlds", type=cli.positive_int, default=16,
                        help="worlds per cell, each one stream for the horizon")
    parser.add_argument("--horizon", type=cli.positive_int, default=800,
                        help="steps each world runs")
    parser.add_argument("--warmup", type=cli.non_negative_int, default=150,
                        help="flights scheduled before this step are not measured")
    parser.add_argument("--cooldown", type=cli.non_negative_int, default=300,
                        help="nor those scheduled in the last this many steps")
    parser.add_argument("--uavs", type=uavs_arg, default="auto", metavar="N|auto",
                        help="slots per world, or auto: sized to each inflow")
    parser.add_argument("--seed", type=int, default=0, help="evaluation seed of every cell")
    parser.add_argument("--safety", choices=SAFETY_MODES, default="none",
                        help="fly every policy through this safety filter (SafetyConfig."
                             "mode, docs/safety.md); its cells and table rows are named "
                             "POLICY+cbf / POLICY+rta, so one folder can hold both")
    parser.add_argument("--no-run", action="store_true",
                        help="run no cell: write the tables from the cells already in --out "
                             "(a sweep not finished shows the rates it passed so far)")
    add_backend_option(parser)
    cells.add_parallel_options(parser)
    parser.add_argument("--out", type=Path, default=Path("out") / "capacity",
                        help="output folder (the shipped tables: --out results/capacity)")
    args = parser.parse_args(argv)
    if not 0.0 < args.target <= 1.0:
        parser.error(f"--target must be in (0, 1], got {args.target}")
    args.backend = chosen_backend(parser, args.backend)
    if args.warmup + args.cooldown >= args.horizon:
        parser.error(f"--warmup ({args.warmup}) and --cooldown ({args.cooldown}) must leave "
                     f"part of --horizon ({args.horizon}) to measure")
    try:
        args.policies = [s if s == "scripted" else str(shipped.existing(s))
                         for s in args.policies]
    except (ValueError, FileNotFoundError) as err:
        parser.error(f"{err} (or use 'scripted')")
    for route in args.routes:
        try:
            corridor_count(route)
        except ValueError as err:
            parser.error(f"--routes {route}: {err}")
    if args.ray is not None:
        from mjcorridor.evaluation import ray_backend  # noqa: F401  (no Ray: one error line, before any work)
    settings = Settings(args.worlds, args.horizon, args.warmup, args.cooldown, args.uavs,
                        args.seed, args.target, args.max_delay, args.resolution, args.beyond,
                        args.safety)
    pairs, notes = fitting([(s, r) for r in args.routes for s in args.policies])
    for note in notes:
        print(note)
    grid = tuple(sorted(set(args.rates)))
    args.out.mkdir(parents=True, exist_ok=True)
    _, stale, unmarked = current_rows(cells.load_cells(args.out), pairs)
    if stale:
        print(f"{stale} cell{'s' if stale > 1 else ''} stale (their policy file or scenario "
              "changed since): computed again where the sweep needs them")
    note = cells.unfingerprinted_note(unmarked, args.out)
    if note:
        print(note)
    error, rounds = None, 0
    while True:      # the grid, then one bisection step of every unsettled pair per round
        rows = current_rows(cells.load_cells(args.out), pairs)[0]
        found, todo = capacities(rows, pairs, settings, grid)
        if not todo or error or args.no_run:
            break
        rounds += 1
        print(f"round {rounds}: {len(todo)} cells ({len(found)} of {len(pairs)} policy-route "
              "pairs past the grid)")
        error = run_todo(todo, args.out, args.workers, args.ray, args.backend)
    tables = {**settled(rows, settings, grid), **found}
    if args.no_run:
        found = tables = partial(rows, settings, tables)
    write_outputs(rows, tables, settings, args.out, notes)
    for (policy, route), (lo, hi, converged) in sorted(found.items()):
        print(f"{route:<14} {policy:<14} capacity " + capacity_text(
            {"capacity": lo, "first_failing": float("nan") if hi is None else hi,
             "converged": converged}))
    print(f"tables and plot in {args.out}/")
    if error:
        raise SystemExit(error)
    return found
