"""The safety filter's measured runs (issue 29, results/safety/): each policy flown with and
without the filter on the same episodes (the same seed per scenario), kinematic mode.

    python -m eval.safety [--episodes 20] [--cttc-episodes 100] [--out out/safety]
    mjcorridor safety ...   (the same)

Cells: htransrl-l20 and htransrl-l21 at N = 36 with transrl-obstacles and the scripted
baseline, each with --safety none and cbf (and any --modes given); cttc N = 5 with
transrl-4 and cbf. Seeds 2900 + cell group (used for nothing else). Written to OUT:
safety.csv (one row per cell, appended as each cell finishes: a rerun skips the cells
already there), safety.md (arrival with its 95% Wilson interval, violations per UAV =
collision + obstacle + breach rates, mean travel time, the safety figures of
mjcorridor.evaluate's SafetyFigures) and cdf.png (the per-episode minimum separations,
evaluation.safety_metrics.plot_cdf; the minima kept in minima.npz).
"""

from __future__ import annotations

import csv
import time
from pathlib import Path

import numpy as np

import mjcorridor as mjc
from mjcorridor import cli, shipped
from mjcorridor.config import SAFETY_MODES
from mjcorridor.evaluate import SAFETY_COLUMNS
from mjcorridor.evaluation import intervals
from mjcorridor.evaluation.safety_metrics import plot_cdf

COLUMNS = ("where", "policy", "num_uavs", "episodes", "seed", "arrival_rate",
           "violation_rate", "collision_rate", "obstacle_rate", "breach_rate",
           "timeout_rate", "mean_travel_time", *SAFETY_COLUMNS, "uav_steps", "seconds")
SEEDS = {"htransrl-l20": 2920, "htransrl-l21": 2921, "cttc": 2905}
POLICIES = ("transrl-obstacles", "scripted", "transrl-4")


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


def key(cell: dict) -> tuple:
    return tuple(str(cell[k]) for k in ("where", "policy", "safety", "num_uavs", "episodes",
                                        "seed"))


def run(cell: dict) -> tuple[dict, dict[str, np.ndarray]]:
    """One cell's row and its per-episode minimum separations."""
    scenario = cell["where"] if cell["where"].startswith("htransrl") else None
    config = mjc.scenario(scenario).config if scenario else None
    policy = (mjc.ScriptedPolicy(config) if cell["policy"] == "scripted"
              else mjc.load_policy(shipped.existing(cell["policy"])))
    start = time.perf_counter()
    result = mjc.evaluate(policy, route=None if scenario else cell["where"], scenario=scenario,
                          num_uavs=cell["num_uavs"], episodes=cell["episodes"],
                          seed=cell["seed"], test=None if scenario else True,
                          num_worlds=cell["episodes"], safety=cell["safety"],
                          name=cell["policy"], progress=False)
    d = result.as_dict()
    row = {**cell, **{k: d[k] for k in COLUMNS if k in d},
           "violation_rate": result.collision_rate + result.obstacle_rate + result.breach_rate,
           "seconds": round(time.perf_counter() - start, 1)}
    return row, result.episode_minima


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


def main(argv: list[str] | None = None) -> Path:
    p = cli.ArgumentParser(prog="mjcorridor safety", description=__doc__)
    p.add_argument("--episodes", type=cli.positive_int, default=20,
                   help="episodes per N = 36 cell")
    p.add_argument("--cttc-episodes", type=cli.positive_int, default=100,
                   help="episodes of the cttc N = 5 cell")
    p.add_argument("--modes", nargs="+", choices=SAFETY_MODES,
                   default=["none", "cbf"], help="the safety modes of the N = 36 cells")
    p.add_argument("--where", nargs="+", choices=sorted(SEEDS), default=None,
                   help="run only the cells of these scenarios or routes (default: all; the "
                        "tables and plot show every cell in OUT)")
    p.add_argument("--policies", nargs="+", choices=POLICIES, default=None,
                   help="run only the cells of these policies (default: all)")
    p.add_argument("--out", type=Path, default=Path("out") / "safety",
                   help="output folder (the shipped one: --out results/safety)")
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    table, store = args.out / "safety.csv", args.out / "minima.npz"
    rows = list(csv.DictReader(table.open())) if table.exists() else []
    minima = dict(np.load(store)) if store.exists() else {}
    done = {key(r) for r in rows}
    for cell in cells(args.episodes, args.cttc_episodes, args.modes, args.where,
                      args.policies):
        if key(cell) in done:
            continue
        row, mins = run(cell)
        print(" ".join(f"{k}={row[k]}" for k in ("where", "policy", "safety", "arrival_rate",
                                                  "violation_rate", "intervention_rate",
                                                  "seconds")), flush=True)
        rows.append(row)
        minima.update({f"{'|'.join(key(cell))}|{kind}": v for kind, v in mins.items()})
        with table.open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=COLUMNS)
            writer.writeheader()
            writer.writerows({k: r[k] for k in COLUMNS} for r in rows)
        np.savez(store, **minima)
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
    plot_cdf(runs, args.out / "cdf.png", d_safe=mjc.EnvConfig().limits.d_safe)
    print((args.out / "safety.md").read_text())
    return args.out
