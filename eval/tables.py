"""Tables (CSV, Markdown) and plots (PNG) of the arrival-rate sweeps of eval/arrival.py."""

from __future__ import annotations

import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

# The reference implementation's published per-UAV arrival rates on cttc (its test_data.json).
REFERENCE_FIG6 = {
    "TransRL-1": (.51, .50, .52, .49, .48, .47, .46, .45),
    "TransRL-2": (.76, .74, .71, .68, .64, .62, .60, .57),
    "TransRL-3": (.90, .90, .90, .90, .88, .87, .87, .84),
    "TransRL-4": (.93, .94, .92, .91, .91, .91, .89, .89),
}
REFERENCE_UAVS = tuple(range(2, 10))

COLUMNS = ("figure", "model", "route", "num_uavs", "episodes", "seed", "arrival_rate",
           "collision_rate", "breach_rate", "timeout_rate", "mean_travel_time")
TITLES = {4: "Fig. 4: TransRL-n on n-corridor test routes",
          5: "Fig. 5: N = 5 UAVs, 1..4 corridors",
          6: "Fig. 6: route cttc"}


def series(rows: list[dict], figure: int) -> dict[str, dict[int, float]]:
    """{row label: {x: arrival rate}}; x is N (figs 4, 6) or the corridor count (fig 5)."""
    out: dict[str, dict[int, float]] = {}
    for r in rows:
        if r["figure"] != figure:
            continue
        label = r["model"] if figure != 4 or r["model"] != "scripted" else (
            f"scripted ({r['route']} corridors)")
        x = int(r["route"]) if figure == 5 else int(r["num_uavs"])
        out.setdefault(label, {})[x] = float(r["arrival_rate"])
    return dict(sorted(out.items()))


def markdown(table: dict[str, dict[int, float]], figure: int) -> str:
    xs = sorted({x for row in table.values() for x in row})
    head = "corridors" if figure == 5 else "N"
    lines = [f"| model \\ {head} | " + " | ".join(map(str, xs)) + " |",
             "|---|" + "---|" * len(xs)]
    for label, row in table.items():
        lines.append(f"| {label} | " + " | ".join(f"{row[x]:.3f}" if x in row else ""
                                                  for x in xs) + " |")
    if figure == 6:
        for label, values in REFERENCE_FIG6.items():
            ref = dict(zip(REFERENCE_UAVS, values, strict=True))
            lines.append(f"| {label} (reference) | " + " | ".join(
                f"{ref[x]:.2f}" if x in ref else "" for x in xs) + " |")
    return "\n".join(lines) + "\n"


def colour(label: str) -> str:
    """One colour per model, shared by our line and the reference line of that model."""
    for n in range(1, 5):
        if label.startswith(f"TransRL-{n}"):
            return f"C{n - 1}"
    return "k"


def plot(table: dict[str, dict[int, float]], figure: int, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for label, row in table.items():
        xs = sorted(row)
        ax.plot(xs, [row[x] for x in xs], marker="o", label=label, color=colour(label),
                alpha=1.0 if label.startswith("TransRL") or figure != 4 else 0.5)
    if figure == 6:
        for label, values in REFERENCE_FIG6.items():
            ax.plot(REFERENCE_UAVS, values, linestyle="--", alpha=0.6, color=colour(label),
                    label=f"{label} (reference)")
    ax.set_xlabel("number of corridors" if figure == 5 else "number of UAVs N")
    ax.set_ylabel("per-UAV arrival rate")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.set_title(TITLES[figure])
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_figures(rows: list[dict], figures: list[int], out: Path) -> None:
    """Write OUT/fig{k}.csv (every cell, long form), .md (pivot) and .png for each figure."""
    out.mkdir(parents=True, exist_ok=True)
    for figure in figures:
        mine = sorted((r for r in rows if r["figure"] == figure),
                      key=lambda r: (r["model"], str(r["route"]), int(r["num_uavs"])))
        with (out / f"fig{figure}.csv").open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=COLUMNS, extrasaction="ignore")
            writer.writeheader()
            writer.writerows(mine)
        table = series(mine, figure)
        (out / f"fig{figure}.md").write_text(f"{TITLES[figure]}, per-UAV arrival rate\n\n"
                                             + markdown(table, figure))
        plot(table, figure, out / f"fig{figure}.png")
