"""The safety filter's measured runs (issue 29, results/safety/): each policy flown with and
without the filter on the same episodes (the same seed per scenario), kinematic mode.

    python -m eval.safety [--episodes 20] [--cttc-episodes 100] [--out out/safety]
    mjcorridor safety ...   (the same)
    mjcorridor safety --sweep 5 12 24 36 --episodes 40 --out results/safety

Cells: htransrl-l20 and htransrl-l21 at N = 36 with transrl-obstacles and the scripted
baseline, each with --safety none and cbf (and any --modes given); cttc N = 5 with
transrl-4 and cbf. Seeds 2900 + cell group (used for nothing else). Written to OUT:
safety.csv (one row per cell, appended as each cell finishes: a rerun skips the cells
already there), safety.md (arrival with its 95% Wilson interval, violations per UAV =
collision + obstacle + breach rates, mean travel time, the safety figures of
mjcorridor.evaluate's SafetyFigures) and cdf.png (the per-episode minimum separations of
the htransrl cells, evaluation.safety_metrics.plot_cdf; not written without one; the
minima kept in minima.npz).

--sweep N ... measures arrival and violations against N instead: on htransrl-l21 the
scripted baseline and transrl-obstacles, on cttc (test mode) transrl-4, each at every N
given, with and without the filter (--modes), --episodes per cell, on the same episodes
for every mode (the place's seed). Written to OUT: sweep.csv (one row per cell with the
95% Wilson intervals of arrival and violations per UAV over its N x episodes UAVs,
appended as each cell finishes: a rerun skips the cells there), sweep.md (the two tables)
and sweep.png (both rates against N, evaluation.filter_figure.plot).
"""

from __future__ import annotations

import csv
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

import mjcorridor as mjc
from mjcorridor import cli, shipped
from mjcorridor.config import SAFETY_MODES
from mjcorridor.evaluate import SAFETY_COLUMNS
from mjcorridor.evaluation import filter_figure, intervals
from mjcorridor.evaluation.capacity import add_backend_option, chosen_backend
from mjcorridor.evaluation.safety_metrics import plot_cdf

COLUMNS = ("where", "policy", "num_uavs", "episodes", "seed", "arrival_rate",
           "violation_rate", "collision_rate", "obstacle_rate", "breach_rate",
           "timeout_rate", "mean_travel_time", *SAFETY_COLUMNS, "uav_steps", "seconds")
SEEDS = {"htransrl-l20": 2920, "htransrl-l21": 2921, "cttc": 2905}
POLICIES = ("transrl-obstacles", "scripted", "transrl-4")
CTTC_EPISODES = 100
"""Default episodes of the cttc N = 5 cell."""
SWEEP = {"htransrl-l21": ("scripted", "transrl-obstacles"), "cttc": ("transrl-4",)}
"""The policies of each place in the --sweep cells."""
RATES = ("arrival_rate", "violation_rate")
"""The sweep's rates with 95% intervals (sweep.csv's <rate>_low and <rate>_high)."""
SWEEP_COLUMNS = (*COLUMNS, *(f"{r}_{end}" for r in RATES for end in ("low", "high")))


def cells(episodes: int, cttc_episodes: int, modes: list[str],
          where: list[str] | None = None, policies: list[str] | None = None) -> list[dict]:
    """The cells to run, in order (those of the places in `where` and the `policies`;
    None: all)."""
    out = [{"where": where, "policy": policy, "safety": mode, "num_uavs": 36,
            "episodes": episodes, "seed": SEEDS[where]}
           for where in ("htransrl-l20", "htransrl-l21")
           for policy in ("transrl-obstacles", "scripted") for mode in modes]
    out.append({"where": "cttc", "policy": "transrl-4", "safety": "cbf", "num_uavs": 5,
                "episodes": cttc_episodes, "seed": SEEDS["cttc"]})
    return [c for c in out if (where is None or c["where"] in where)
            and (policies is None or c["policy"] in policies)]


def sweep_cells(counts: list[int], episodes: int, modes: list[str],
                where: list[str] | None = None, policies: list[str] | None = None
                ) -> list[dict]:
    """The --sweep cells in order: SWEEP's policies of each place at every N of `counts`
    and mode of `modes` (those of `where` and `policies`; None: all)."""
    return [{"where": place, "policy": policy, "safety": mode, "num_uavs": n,
             "episodes": episodes, "seed": SEEDS[place]}
            for place, chosen in SWEEP.items() for policy in chosen for mode in modes
            for n in counts
            if (where is None or place in where) and (policies is None or policy in policies)]


def key(cell: dict) -> tuple:
    return tuple(str(cell[k]) for k in ("where", "policy", "safety", "num_uavs", "episodes",
                                        "seed"))


def run(cell: dict, backend: str = "numpy") -> tuple[dict, dict[str, np.ndarray]]:
    """One cell's row and its per-episode minimum separations, stepped on `backend` (the
    same results on either): a scenario's route, config and test mode, or a route in test
    mode with the policy's own config."""
    from mjcorridor.policies import env_config_for

    preset = mjc.scenario(cell["where"]) if cell["where"].startswith("htransrl") else None
    config = preset.config if preset else None
    policy = (mjc.ScriptedPolicy(config) if cell["policy"] == "scripted"
              else mjc.load_policy(shipped.existing(cell["policy"])))
    config = replace(env_config_for(policy, config), backend=backend)
    start = time.perf_counter()
    result = mjc.evaluate(policy, route=preset.route if preset else cell["where"],
                          config=config, num_uavs=cell["num_uavs"], episodes=cell["episodes"],
                          seed=cell["seed"], test=preset.test if preset else True,
                          num_worlds=cell["episodes"], safety=cell["safety"],
                          name=cell["policy"], progress=False)
    d = result.as_dict()
    row = {**cell, **{k: d[k] for k in COLUMNS if k in d},
           "violation_rate": result.collision_rate + result.obstacle_rate + result.breach_rate,
           "seconds": round(time.perf_counter() - start, 1)}
    return with_intervals(row), result.episode_minima


def markdown(rows: list[dict]) -> str:
    """The table of the rows (see the module docstring)."""
    lines = ["| where | policy | safety | N | episodes | arrival [95% interval] | "
             "violations per UAV | mean travel time | intervention rate | mean correction | "
             "infeasible UAV-steps | episodes with a violation | smallest pair / wall / "
             "obstacle separation |", "|---" * 13 + "|"]
    for r in rows:
        uavs = int(r["num_uavs"]) * int(r["episodes"])
        lines.append(
            f"| {r['where']} | {r['policy']} | {r['safety']} | {r['num_uavs']} | "
            f"{r['episodes']} | {intervals.text(float(r['arrival_rate']), uavs)} | "
            f"{float(r['violation_rate']):.4f} | {float(r['mean_travel_time']):.1f} | "
            f"{float(r['intervention_rate']):.3f} | {float(r['mean_correction']):.4f} | "
            f"{r['infeasible_steps']} | {r['violation_episodes']} of {r['episodes']} | "
            f"{float(r['min_pair']):.2f} / {float(r['min_wall']):.2f} / "
            f"{float(r['min_obstacle']):.2f} |")
    return "\n".join(lines) + "\n"


def with_intervals(row: dict) -> dict:
    """A sweep row with RATES' 95% Wilson intervals over its N x episodes UAVs."""
    return {**row, **intervals.columns(row, int(row["num_uavs"]) * int(row["episodes"]),
                                       RATES)}


def sweep_rows(rows: list[dict]) -> list[dict]:
    """sweep.csv's rows as the figure reads them (those read back from the CSV and those
    just run alike): numbers, the policy labelled by place."""
    rates = SWEEP_COLUMNS[len(COLUMNS):]
    return [{**r, "label": f"{r['where']}: {r['policy']}", "num_uavs": int(r["num_uavs"]),
             "episodes": int(r["episodes"]), "seed": int(r["seed"]),
             **{k: float(r[k]) for k in RATES + rates}}
            for r in rows]


def sweep_markdown(rows: list[dict]) -> str:
    """Arrival and violations per UAV against N: a row per place, policy and filter."""
    counts = sorted({r["num_uavs"] for r in rows})
    labels = list(dict.fromkeys(filter_figure.policy_name(r, "label") for r in rows))
    runs = sorted({(r["where"], r["episodes"], r["seed"]) for r in rows})
    lines = ["Safety filter against N, kinematic mode (mjcorridor safety --sweep): per-UAV "
             "rates over N x episodes UAVs, in brackets the 95% Wilson interval; violations "
             "= collision + obstacle-hit + breach rate. Episodes per cell, seed: "
             + "; ".join(f"{w} {e}, seed {s}" for w, e, s in runs) + ".", ""]
    for title, rate in (("Arrival rate", "arrival_rate"),
                        ("Violations per UAV", "violation_rate")):
        lines += [f"### {title}", "", "| policy \\ N | " + " | ".join(map(str, counts))
                  + " |", "|---|" + "---|" * len(counts)]
        for label in labels:
            cell = {r["num_uavs"]: r for r in rows
                    if filter_figure.policy_name(r, "label") == label}
            lines.append(f"| {label} | " + " | ".join(
                filter_figure.ci(cell[n], rate) if n in cell else "-" for n in counts) + " |")
        lines.append("")
    return "\n".join(lines)


def measure(todo: list[dict], table: Path, columns: tuple[str, ...], backend: str,
            store: Path | None = None) -> list[dict]:
    """The rows of `table` (a CSV of `columns`) with the cells of `todo` not in it run and
    appended, each written as it finishes; their per-episode minima added to `store` (an
    npz) when given."""
    rows = list(csv.DictReader(table.open())) if table.exists() else []
    minima = dict(np.load(store)) if store is not None and store.exists() else {}
    done = {key(r) for r in rows}
    todo = [c for c in todo if key(c) not in done]
    for k, cell in enumerate(todo):
        row, mins = run(cell, backend)
        print(f"[{k + 1}/{len(todo)}] " + " ".join(
            f"{c}={row[c]}" for c in ("where", "policy", "safety", "num_uavs",
                                      "arrival_rate", "violation_rate",
                                      "intervention_rate", "seconds")), flush=True)
        rows.append(row)
        with table.open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=columns)
            writer.writeheader()
            writer.writerows({c: r[c] for c in columns} for r in rows)
        if store is not None:
            minima.update({f"{'|'.join(key(cell))}|{kind}": v for kind, v in mins.items()})
            np.savez(store, **minima)
    return rows


def write_sweep(rows: list[dict], out: Path) -> None:
    """OUT/sweep.md and OUT/sweep.png from sweep.csv's rows."""
    figure = sweep_rows(rows)
    (out / "sweep.md").write_text(sweep_markdown(figure) + "\n")
    filter_figure.plot(figure, out / "sweep.png", "num_uavs", "safety filter", "N (UAVs)",
                       model="label")


def main(argv: list[str] | None = None) -> Path:
    p = cli.ArgumentParser(prog="mjcorridor safety", description=__doc__)
    p.add_argument("--episodes", type=cli.positive_int, default=20,
                   help="episodes per N = 36 cell (with --sweep: per cell)")
    p.add_argument("--cttc-episodes", type=cli.positive_int, default=None,
                   help=f"episodes of the cttc N = 5 cell (default {CTTC_EPISODES}; not "
                        "with --sweep)")
    p.add_argument("--sweep", nargs="+", type=cli.positive_int, default=None, metavar="N",
                   help="measure arrival and violations against these N instead (SWEEP's "
                        "policies and places, with and without the filter)")
    p.add_argument("--modes", nargs="+", choices=SAFETY_MODES,
                   default=["none", "cbf"],
                   help="the safety modes of the N = 36 cells (and of the --sweep cells)")
    p.add_argument("--where", nargs="+", choices=sorted(SEEDS), default=None,
                   help="run only the cells of these scenarios or routes (default: all; the "
                        "tables and plot show every cell in OUT)")
    p.add_argument("--policies", nargs="+", choices=POLICIES, default=None,
                   help="run only the cells of these policies (default: all)")
    add_backend_option(p)
    p.add_argument("--out", type=Path, default=Path("out") / "safety",
                   help="output folder (the shipped one: --out results/safety)")
    args = p.parse_args(argv)
    backend = chosen_backend(p, args.backend)
    if args.sweep is not None and args.cttc_episodes is not None:
        p.error("--cttc-episodes is not an option of --sweep (its cells take --episodes)")
    if args.sweep is not None:
        todo = sweep_cells(sorted(set(args.sweep)), args.episodes, args.modes, args.where,
                           args.policies)
        if not todo:
            p.error("--where and --policies leave no --sweep cell (its policies: "
                    + "; ".join(f"{w}: {', '.join(c)}" for w, c in SWEEP.items()) + ")")
        args.out.mkdir(parents=True, exist_ok=True)
        write_sweep(measure(todo, args.out / "sweep.csv", SWEEP_COLUMNS, backend), args.out)
        print((args.out / "sweep.md").read_text())
        return args.out
    args.out.mkdir(parents=True, exist_ok=True)
    store = args.out / "minima.npz"
    rows = measure(cells(args.episodes, args.cttc_episodes or CTTC_EPISODES, args.modes, args.where,
                         args.policies), args.out / "safety.csv", COLUMNS, backend, store)
    minima = dict(np.load(store)) if store.exists() else {}
    (args.out / "safety.md").write_text(
        "Safety filter, kinematic mode (python -m eval.safety): per-UAV rates over N x "
        "episodes UAVs\n\n" + markdown(rows))
    runs = {}
    for r in rows:
        if r["where"] == "cttc":
            continue
        prefix = "|".join(key(r))
        runs[f"{r['where']} {r['policy']} {r['safety']} ({r['episodes']} ep.)"] = {
            f"world_min_{kind}": minima[f"{prefix}|{kind}"] for kind in ("pair", "wall",
                                                                         "obstacle")}
    if runs:
        plot_cdf(runs, args.out / "cdf.png", d_safe=mjc.EnvConfig().limits.d_safe)
    print((args.out / "safety.md").read_text())
    return args.out
