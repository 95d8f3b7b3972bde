"""Score and plot the safety-in-the-loop comparison (README.md here): each final policy of
runs/safety-in-loop/ on one fixed test set, without and with the CBF filter, and arrival
against env steps for both training arms (mean of the seeds, min-max band).

    .venv/bin/python results/training/safety-in-loop/score.py
"""

from __future__ import annotations

import csv
import dataclasses
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import matplotlib
import numpy as np

import mjcorridor as mjc
from mjcorridor.policies import env_config_for

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

HERE = Path(__file__).resolve().parent
RUNS = HERE.parents[2] / "runs" / "safety-in-loop"
ARMS, SEEDS = ("none", "cbf"), (0, 1, 2)
TEST_SEED, EPISODES = 29_531, 50      # the test set: used for nothing else
COLUMNS = ("trained", "seed", "flown", "arrival", "violations", "collided", "breached",
           "timeout", "travel_time", "intervention_rate", "infeasible_steps")


def score(trained: str, seed: int, flown: str) -> dict:
    policy = mjc.load_policy(RUNS / f"{trained}-seed{seed}" / "checkpoints" / "final.pt")
    config = dataclasses.replace(env_config_for(policy), backend="numba")
    r = mjc.evaluate(policy, route=2, num_uavs=5, episodes=EPISODES, seed=TEST_SEED,
                     test=True, config=config, safety=flown, num_worlds=EPISODES,
                     progress=False)
    return {"trained": trained, "seed": seed, "flown": flown, "arrival": r.arrival_rate,
            "violations": r.collision_rate + r.breach_rate + r.obstacle_rate,
            "collided": r.collision_rate, "breached": r.breach_rate,
            "timeout": r.timeout_rate, "travel_time": r.mean_travel_time,
            "intervention_rate": r.intervention_rate, "infeasible_steps": r.infeasible_steps}


def progress(arm: str, seed: int) -> dict[str, np.ndarray]:
    with (RUNS / f"{arm}-seed{seed}" / "progress.csv").open() as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows])
            for k in ("global_step", "arrival_rate", "validation_arrival")}


def plot(out: Path) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    for arm, color in zip(ARMS, ("C0", "C3"), strict=True):
        runs = [progress(arm, s) for s in SEEDS]
        label = "trained without the filter" if arm == "none" else "trained with cbf in the loop"
        for ax, key in zip(axes, ("arrival_rate", "validation_arrival"), strict=True):
            y, steps = np.array([r[key] for r in runs]), runs[0]["global_step"]
            if key == "arrival_rate":   # each update's finished episodes: a trailing 5-mean
                y = np.array([np.convolve(row, np.ones(5) / 5, mode="valid") for row in y])
                steps = steps[4:]
            ok = np.isfinite(y).all(axis=0)
            ax.plot(steps[ok], y[:, ok].mean(0), color=color, label=label,
                    marker="o" if key != "arrival_rate" else None)
            ax.fill_between(steps[ok], y[:, ok].min(0), y[:, ok].max(0), color=color,
                            alpha=0.2)
    axes[0].set_title("training episodes (as flown: cbf arm with the filter)")
    axes[1].set_title("validation, 50 test episodes, without the filter")
    for ax in axes:
        ax.set_xlabel("env steps")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("arrival rate (mean of 3 seeds, min-max band)")
    axes[1].legend(loc="upper left")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)


def table(rows: list[dict]) -> str:
    """The README's table: the means over the seeds of each (trained, flown) cell (travel
    time over the seeds with an arrival)."""
    lines = ["| trained | flown | arrival (mean; per seed) | violations per UAV | timeout | "
             "travel time | intervention rate |", "|---|---|---|---|---|---|---|"]
    for arm in ARMS:
        for flown in ARMS:
            cell = [r for r in rows if r["trained"] == arm and r["flown"] == flown]
            mean = {k: np.nanmean([float(r[k]) for r in cell]) for k in COLUMNS[3:]}
            seeds = ", ".join(f"{float(r['arrival']):.3f}" for r in cell)
            lines.append(f"| {arm} | {flown} | {mean['arrival']:.3f} ({seeds}) | "
                         f"{mean['violations']:.3f} | {mean['timeout']:.3f} | "
                         f"{mean['travel_time']:.1f} | {mean['intervention_rate']:.3f} |")
    return "\n".join(lines)


def main() -> None:
    cells = [(arm, seed, flown) for arm in ARMS for seed in SEEDS for flown in ARMS]
    with ProcessPoolExecutor(4, mp_context=multiprocessing.get_context("spawn")) as pool:
        rows = list(pool.map(score, *zip(*cells, strict=True)))
    with (HERE / "scores.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    print(table(rows))
    plot(HERE / "arrival_vs_steps.png")


if __name__ == "__main__":
    main()
