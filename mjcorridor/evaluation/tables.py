"""Tables (CSV, Markdown) and plots (PNG) of the arrival-rate sweeps of arrival.py.

Every table gives each cell's episode count and, for the arrival rate of our cells, its 95%
Wilson interval over the cell's N x episodes UAVs (intervals.py), in brackets in Markdown
and as ``arrival_rate_low`` / ``arrival_rate_high`` in the CSVs; the published reference
rows have none (their counts are not published). ``write_figures(..., plots=False)``
rewrites the tables alone, as ``mjcorridor tables`` does from the CSVs."""

from __future__ import annotations

import csv
from collections.abc import Mapping
from pathlib import Path

import matplotlib

from mjcorridor.evaluate import JUNCTION_REACH
from mjcorridor.evaluation import intervals
from mjcorridor.networks import RADIUS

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
           "collision_rate", "breach_rate", "timeout_rate", "mean_travel_time",
           "arrival_rate_low", "arrival_rate_high")
TITLES = {4: "Fig. 4: TransRL-n on n-corridor test routes",
          5: "Fig. 5: N = 5 UAVs, 1..4 corridors",
          6: "Fig. 6: route cttc"}

HTRANSRL = "htransrl"
HTRANSRL_LEVELS = {20: "htransrl-l20", 21: "htransrl-l21"}
"""HTransRL test level -> scenario name (mjcorridor.scenarios)."""
HTRANSRL_REFERENCE = Path(__file__).with_name("htransrl_reference.csv")
"""HTransRL's published per-UAV rates (source in the file's header comment)."""
HTRANSRL_REFERENCE_MODELS = ("HTransRL-T", "HD-F", "DS-F")
"""The published models shown beside ours."""
HTRANSRL_COLUMNS = ("model", "source", "level", "scenario", "route", "num_uavs", "episodes",
                    "seed", "arrival_rate", "obstacle_rate", "collision_rate", "breach_rate",
                    "timeout_rate", "mean_travel_time", "arrival_rate_low", "arrival_rate_high")
HTRANSRL_TITLE = ("HTransRL protocol: levels 20 (cttcttc) and 21 (cttcttcttc), 4 static + 3 "
                  "mobile obstacles, test mode")

NETWORKS = "networks"
NETWORK_SCENARIOS = ("net-merge", "net-split", "net-diamond", "net-diamond-obstacles")
"""The scenarios (mjcorridor.scenarios) of the networks figure, in table order."""
NETWORK_COLUMNS = ("model", "scenario", "layout", "num_uavs", "episodes", "seed", "pair",
                   "uavs", "arrival_rate", "collision_rate", "breach_rate", "obstacle_rate",
                   "timeout_rate", "mean_travel_time", "merge_conflicts", "split_conflicts",
                   "conflict_rate", "arrival_rate_low", "arrival_rate_high")
"""networks.csv: per cell one row of pair "all" (every UAV; the junction conflicts), then
one row per origin-destination pair ("disc_<o> -> disc_<d>"; conflicts left blank)."""
NETWORK_TITLE = ("Corridor networks: net-merge, net-split, net-diamond (no obstacles) and "
                 "net-diamond-obstacles (4 static + 3 mobile)")


def uavs(row: dict) -> int:
    """The UAVs a cell's rates count: N x episodes."""
    return int(row["num_uavs"]) * int(row["episodes"])


def series(rows: list[dict], figure: int, value=lambda r: float(r["arrival_rate"])
           ) -> dict[str, dict[int, object]]:
    """{row label: {x: value(row)}} (default the arrival rate); x is N (figs 4, 6) or the
    corridor count (fig 5)."""
    out: dict[str, dict[int, object]] = {}
    for r in rows:
        if r["figure"] != figure:
            continue
        label = r["model"] if figure != 4 or r["model"] != "scripted" else (
            f"scripted ({r['route']} corridors)")
        x = int(r["route"]) if figure == 5 else int(r["num_uavs"])
        out.setdefault(label, {})[x] = value(r)
    return dict(sorted(out.items()))


def markdown(table: dict[str, dict[int, str]], figure: int) -> str:
    """The model x N (fig 5: x corridors) pivot of `table`'s cell texts, then the reference
    rows (fig 6)."""
    xs = sorted({x for row in table.values() for x in row})
    head = "corridors" if figure == 5 else "N"
    lines = [f"| model \\ {head} | " + " | ".join(map(str, xs)) + " |",
             "|---|" + "---|" * len(xs)]
    for label, row in table.items():
        lines.append(f"| {label} | " + " | ".join(row.get(x, "") for x in xs) + " |")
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


def write_csv(path: Path, columns: tuple[str, ...] | list[str], rows: list[dict]) -> None:
    """`rows` as a CSV of `columns` (other keys ignored)."""
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)


def episode_text(rows: list[dict]) -> str:
    """``2000 episodes per cell`` (or the counts found) and what the brackets hold."""
    counts = sorted({int(r["episodes"]) for r in rows})
    return (f"{'/'.join(map(str, counts)) or 'no'} episodes per cell; in brackets the 95% "
            "Wilson interval over the cell's N x episodes UAVs")


def write_figures(rows: list[dict], figures: list[int | str], out: Path,
                  notes: Mapping[str, tuple[str, ...]] | None = None,
                  plots: bool = True) -> None:
    """Write OUT/fig{k}.csv (every cell, long form), .md (pivot) and .png for each figure
    (and OUT/htransrl.csv, .md, .png for "htransrl", see write_htransrl, and
    OUT/networks.* for "networks", see write_networks; notes: per figure name, the models
    its sweep skipped or refused, and why; plots False: the tables only)."""
    out.mkdir(parents=True, exist_ok=True)
    notes = notes or {}
    for figure in figures:
        if figure == HTRANSRL:
            write_htransrl(rows, out, notes.get(HTRANSRL, ()), plots)
            continue
        if figure == NETWORKS:
            write_networks(rows, out, notes.get(NETWORKS, ()), plots)
            continue
        mine = sorted(({**r, **intervals.columns(r, uavs(r))} for r in rows
                       if r["figure"] == figure),
                      key=lambda r: (r["model"], str(r["route"]), int(r["num_uavs"])))
        write_csv(out / f"fig{figure}.csv", COLUMNS, mine)
        texts = series(mine, figure, lambda r: intervals.text(r["arrival_rate"], uavs(r)))
        (out / f"fig{figure}.md").write_text(
            f"{TITLES[figure]}, per-UAV arrival rate, {episode_text(mine)}\n\n"
            + markdown(texts, figure))
        if plots:
            plot(series(mine, figure), figure, out / f"fig{figure}.png")


def htransrl_reference(path: Path = HTRANSRL_REFERENCE,
                       models: tuple[str, ...] = HTRANSRL_REFERENCE_MODELS) -> list[dict]:
    """The published rows of `models` in HTRANSRL_COLUMNS form (label "<model> (reference)";
    the paper gives no timeout rate, its UAV-UAV collision rate is collision_rate)."""
    lines = [line for line in path.read_text().splitlines() if not line.startswith("#")]
    rows = []
    for r in csv.DictReader(lines):
        if r["model"] not in models:
            continue
        level = int(r["level"])
        rows.append({"model": f"{r['model']} (reference)", "source": "HTransRL (published)",
                     "level": level, "scenario": HTRANSRL_LEVELS[level], "route": r["route"],
                     "num_uavs": int(r["num_uavs"]), "episodes": int(r["episodes"]),
                     "seed": "", "arrival_rate": float(r["arrival_rate"]),
                     "obstacle_rate": float(r["obstacle_rate"]),
                     "collision_rate": float(r["uav_collision_rate"]),
                     "breach_rate": float(r["breach_rate"]), "timeout_rate": "",
                     "mean_travel_time": float(r["mean_travel_time"])})
    order = {m: i for i, m in enumerate(models)}
    return sorted(rows, key=lambda r: (order[r["model"].removesuffix(" (reference)")],
                                       r["level"], r["num_uavs"]))


def htransrl_rows(rows: list[dict]) -> list[dict]:
    """Our cells of the htransrl figure in HTRANSRL_COLUMNS form, by model, level and N."""
    level_of = {name: level for level, name in HTRANSRL_LEVELS.items()}
    mine = [{**r, "source": "this repository", "level": level_of[r["scenario"]],
             **intervals.columns(r, uavs(r))} for r in rows if r["figure"] == HTRANSRL]
    return sorted(mine, key=lambda r: (r["model"], r["level"], int(r["num_uavs"])))


def _rate(value: object, digits: int = 3) -> str:
    return "" if value == "" or value is None else f"{float(value):.{digits}f}"


def _arrival(row: dict) -> str:
    """A row's arrival rate, with its interval where the row is ours (a reference row of
    published rates has no counts)."""
    if row.get("source", "").startswith("HTransRL"):
        return _rate(row["arrival_rate"])
    return intervals.text(row["arrival_rate"], uavs(row))


HTRANSRL_PIVOTS = (("arrival_rate", "Arrival rate", 3),
                   ("mean_travel_time", "Mean travel time (steps, UAVs that arrived)", 1))
"""The model x N tables of each level in htransrl.md: column, title, digits."""


def htransrl_markdown(table: list[dict], notes: tuple[str, ...] = ()) -> str:
    """The arrival and travel-time pivots (model x N) of each level, then every cell's
    rates; notes (models not run, and why) under the title."""
    ours = [r for r in table if not r["source"].startswith("HTransRL")]
    lines = [f"{HTRANSRL_TITLE}, per-UAV rates, deterministic policies, "
             f"{episode_text(ours)} (arrival). Reference rows: "
             "HTransRL's published numbers (Yu, Li, Ansari, Sun, IEEE Trans. Mobile "
             "Computing 2025; mjcorridor/evaluation/htransrl_reference.csv).", ""]
    if notes:
        lines += [f"- {note}" for note in notes] + [""]
    for column, title, digits in HTRANSRL_PIVOTS:
        for level, name in HTRANSRL_LEVELS.items():
            cells = [r for r in table if r["level"] == level]
            xs = sorted({int(r["num_uavs"]) for r in cells})
            route = cells[0]["route"] if cells else ""
            lines += [f"## {title}, level {level} ({name}, {route})", "",
                      "| model \\ N | " + " | ".join(map(str, xs)) + " |",
                      "|---|" + "---|" * len(xs)]
            for label in dict.fromkeys(r["model"] for r in cells):
                row = {int(r["num_uavs"]): (_arrival(r) if column == "arrival_rate"
                                            else _rate(r[column], digits))
                       for r in cells if r["model"] == label}
                lines.append(f"| {label} | " + " | ".join(row.get(x, "") for x in xs) + " |")
            lines.append("")
    lines += ["## Every cell", "",
              "| model | level | N | episodes | arrival | obstacle | collision | breach | "
              "timeout | travel time |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in table:
        lines.append(f"| {r['model']} | {r['level']} | {r['num_uavs']} | {r['episodes']} | "
                     f"{_arrival(r)} | "
                     + " | ".join(_rate(r[k]) for k in ("obstacle_rate", "collision_rate",
                                                        "breach_rate", "timeout_rate"))
                     + f" | {_rate(r['mean_travel_time'], 1)} |")
    return "\n".join(lines) + "\n"


def htransrl_plot(table: list[dict], path: Path) -> None:
    """Arrival vs N, one panel per level; reference rows dashed, like the paper's plot."""
    fig, axes = plt.subplots(1, len(HTRANSRL_LEVELS), figsize=(11, 4.2), sharey=True)
    labels = list(dict.fromkeys(r["model"] for r in table))
    for ax, (level, name) in zip(axes, HTRANSRL_LEVELS.items(), strict=True):
        for k, label in enumerate(labels):
            cells = sorted((r for r in table if r["level"] == level and r["model"] == label),
                           key=lambda r: int(r["num_uavs"]))
            if not cells:
                continue
            reference = label.endswith("(reference)")
            ax.plot([int(r["num_uavs"]) for r in cells],
                    [float(r["arrival_rate"]) for r in cells], label=label,
                    color="k" if label == "scripted" else f"C{k}",
                    linestyle="--" if reference else "-", marker="s" if reference else "o",
                    alpha=0.7 if reference else 1.0)
        ax.set_title(f"level {level} ({name})")
        ax.set_xlabel("number of UAVs N")
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("per-UAV arrival rate")
    axes[0].legend(fontsize=7, loc="lower left")
    fig.suptitle(HTRANSRL_TITLE, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_htransrl(rows: list[dict], out: Path, notes: tuple[str, ...] = (),
                   plots: bool = True) -> None:
    """OUT/htransrl.csv (our cells, then the reference rows), .md (with the notes) and
    .png."""
    table = htransrl_rows(rows) + htransrl_reference()
    write_csv(out / f"{HTRANSRL}.csv", HTRANSRL_COLUMNS, table)
    (out / f"{HTRANSRL}.md").write_text(htransrl_markdown(table, notes))
    if plots:
        htransrl_plot(table, out / f"{HTRANSRL}.png")


def _model_order(model: str) -> tuple[bool, str]:
    """The scripted baseline first, then the policies by name."""
    return model != "scripted", model


def network_rows(rows: list[dict]) -> list[dict]:
    """Our cells of the networks figure in NETWORK_COLUMNS form (see there), by model,
    scenario (NETWORK_SCENARIOS order) and N."""
    order = {name: i for i, name in enumerate(NETWORK_SCENARIOS)}
    cells = sorted((r for r in rows if r["figure"] == NETWORKS),
                   key=lambda r: (_model_order(r["model"]), order.get(r["scenario"], len(order)),
                                  r["scenario"], int(r["num_uavs"])))
    table = []
    for r in cells:
        head = {k: r[k] for k in ("model", "scenario", "num_uavs", "episodes", "seed")}
        head["layout"] = r["route"]
        table.append({**head, "pair": "all", "uavs": uavs(r),
                      **{k: r[k] for k in NETWORK_COLUMNS[8:17]},
                      **intervals.columns(r, uavs(r))})
        table += [{**head, "pair": p["label"], **{k: p[k] for k in NETWORK_COLUMNS[7:14]},
                   "merge_conflicts": "", "split_conflicts": "", "conflict_rate": "",
                   **(intervals.columns(p, int(p["uavs"])) if int(p["uavs"]) else {})}
                  for p in r["pairs"]]
    return table


def _pair_arrival(row: dict) -> str:
    """The arrival rate of a networks.csv row (a cell, or one of its pairs) with its
    interval over the row's UAVs ("-" for a pair no UAV was assigned)."""
    return intervals.text(row["arrival_rate"], int(row["uavs"])) if int(row["uavs"]) else "-"


def network_markdown(table: list[dict], notes: tuple[str, ...] = ()) -> str:
    """Arrival pivots (model x N) per scenario, then every cell's overall rates, travel
    time, junction conflicts and per-pair arrival; notes (models refused, and why) under
    the title."""
    overall = [r for r in table if r["pair"] == "all"]
    lines = [f"{NETWORK_TITLE}, per-UAV rates at the episode's end, deterministic policies. "
             f"Junction conflicts: UAVs that collided within {JUNCTION_REACH:g} disc radii "
             f"({JUNCTION_REACH * RADIUS:g} at r = {RADIUS:g}) of a merge or split disc centre "
             f"(mjcorridor.evaluate.JUNCTION_REACH). Arrival: {episode_text(overall)} "
             "(of a pair: over its UAVs).", ""]
    if notes:
        lines += [f"- {note}" for note in notes] + [""]
    for name in dict.fromkeys(r["scenario"] for r in overall):
        cells = [r for r in overall if r["scenario"] == name]
        xs = sorted({int(r["num_uavs"]) for r in cells})
        lines += [f"## Arrival rate, {name}", "",
                  "| model \\ N | " + " | ".join(map(str, xs)) + " |",
                  "|---|" + "---|" * len(xs)]
        for label in dict.fromkeys(r["model"] for r in cells):
            row = {int(r["num_uavs"]): _pair_arrival(r) for r in cells if r["model"] == label}
            lines.append(f"| {label} | " + " | ".join(row.get(x, "") for x in xs) + " |")
        lines.append("")
    lines += ["## Every cell", "",
              "| model | scenario | N | episodes | arrival | collision | breach | obstacle | "
              "timeout | travel time | merge conflicts | split conflicts | arrival per "
              "origin -> destination |", "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in overall:
        pairs = [p for p in table if p["pair"] != "all" and all(
            p[k] == r[k] for k in ("model", "scenario", "num_uavs", "episodes", "seed"))]
        lines.append(f"| {r['model']} | {r['scenario']} | {r['num_uavs']} | {r['episodes']} | "
                     f"{_pair_arrival(r)} | "
                     + " | ".join(_rate(r[k]) for k in ("collision_rate", "breach_rate",
                                                        "obstacle_rate", "timeout_rate"))
                     + f" | {_rate(r['mean_travel_time'], 1)} | {r['merge_conflicts']} | "
                     f"{r['split_conflicts']} | "
                     + "; ".join(f"{p['pair']}: {_pair_arrival(p)}" for p in pairs)
                     + " |")
    return "\n".join(lines) + "\n"


def network_plot(table: list[dict], path: Path) -> None:
    """Arrival vs N, one panel per scenario, one line per model."""
    overall = [r for r in table if r["pair"] == "all"]
    names = list(dict.fromkeys(r["scenario"] for r in overall)) or list(NETWORK_SCENARIOS)
    labels = list(dict.fromkeys(r["model"] for r in overall))
    fig, axes = plt.subplots(1, len(names), figsize=(3.6 * len(names) + 1, 4.2), sharey=True,
                             squeeze=False)
    for ax, name in zip(axes[0], names, strict=True):
        for k, label in enumerate(labels):
            cells = sorted((r for r in overall if r["scenario"] == name and r["model"] == label),
                           key=lambda r: int(r["num_uavs"]))
            if cells:
                ax.plot([int(r["num_uavs"]) for r in cells],
                        [float(r["arrival_rate"]) for r in cells], marker="o", label=label,
                        color="k" if label == "scripted" else f"C{k}")
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("number of UAVs N")
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("per-UAV arrival rate")
    axes[0][0].legend(fontsize=7, loc="lower left")
    fig.suptitle(NETWORK_TITLE, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_networks(rows: list[dict], out: Path, notes: tuple[str, ...] = (),
                   plots: bool = True) -> None:
    """OUT/networks.csv (NETWORK_COLUMNS), .md (with the notes) and .png."""
    table = network_rows(rows)
    write_csv(out / f"{NETWORKS}.csv", NETWORK_COLUMNS, table)
    (out / f"{NETWORKS}.md").write_text(network_markdown(table, notes))
    if plots:
        network_plot(table, out / f"{NETWORKS}.png")
