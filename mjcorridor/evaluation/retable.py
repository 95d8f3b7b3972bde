"""``mjcorridor tables FOLDER...``: rewrite the tables (.md and .csv) of result folders from
their CSVs, running no episode: with each cell's episode count and the 95% Wilson interval
of its arrival rate (intervals.py), computed from the counts the CSVs hold (rate x UAVs).

    mjcorridor tables results results/networks results/capacity results/compare

A folder's fig{4,5,6}.csv, htransrl.csv, networks.csv, capacity.csv (with capacities.csv)
and compare.csv are read back; the plots are left as they are. The notes of a table (models
skipped, and why) are kept from its Markdown file, as is the title of compare.md (which
holds the UAV count, N, that compare.csv did not before; an older compare.csv without
obstacle_rate gets the UAVs that ended in no other outcome). Nothing is written where a
folder holds none of these files: that is an error naming it.
"""

from __future__ import annotations

import csv
import re
from collections.abc import Sequence
from pathlib import Path

from mjcorridor import cli
from mjcorridor.evaluation import capacity, compare_modes, intervals, tables

FIGURES = (4, 5, 6)


def read_csv(path: Path) -> list[dict]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def notes_of(path: Path) -> tuple[str, ...]:
    """The ``- note`` lines above the first section of a Markdown table file."""
    if not path.is_file():
        return ()
    head = path.read_text().split("\n## ")[0]
    return tuple(line[2:] for line in head.splitlines() if line.startswith("- "))


def figure_rows(folder: Path) -> tuple[list[dict], list[int | str]]:
    """The cell rows of the figures a folder's CSVs hold, as the sweep wrote them."""
    rows, figures = [], []
    for figure in FIGURES:
        path = folder / f"fig{figure}.csv"
        if path.is_file():
            rows += [{**r, "figure": figure} for r in read_csv(path)]
            figures.append(figure)
    path = folder / f"{tables.HTRANSRL}.csv"
    if path.is_file():
        rows += [{**r, "figure": tables.HTRANSRL} for r in read_csv(path)
                 if r["source"] == "this repository"]
        figures.append(tables.HTRANSRL)
    path = folder / f"{tables.NETWORKS}.csv"
    if path.is_file():
        rows += network_cells(read_csv(path))
        figures.append(tables.NETWORKS)
    return rows, figures


def network_cells(table: list[dict]) -> list[dict]:
    """networks.csv back into cell rows: each "all" row with the pair rows under it."""
    cells, head = [], ("model", "scenario", "num_uavs", "episodes", "seed")
    for r in table:
        if r["pair"] == "all":
            cells.append({**r, "figure": tables.NETWORKS, "route": r["layout"], "pairs": []})
        else:
            cell = next(c for c in reversed(cells) if all(c[k] == r[k] for k in head))
            cell["pairs"].append({**r, "label": r["pair"]})
    return cells


def capacity_tables(folder: Path) -> None:
    """capacity.csv and capacity.md again from capacity.csv and capacities.csv."""
    numbers = {"rate": float, "uavs": int, "worlds": int, "horizon": int, "warmup": int,
               "cooldown": int, "seed": int, "measured": int,
               **{k: float for k in capacity.COLUMNS if k != "measured"}}
    rows = [{**r, **{k: cast(r[k]) for k, cast in numbers.items()}}
            for r in read_csv(folder / "capacity.csv")]
    summary = [{**s, **{k: float(s[k]) for k in ("capacity", "first_failing", "resolution",
                                                  "target", "max_delay", "vs_scripted")},
                "converged": s["converged"] == "True"}
               for s in read_csv(folder / "capacities.csv")]
    if not rows or not summary:
        raise ValueError(f"{folder}/capacity.csv or capacities.csv holds no rows")
    md = (folder / "capacity.md").read_text() if (folder / "capacity.md").is_file() else ""
    first = rows[0]
    settings = capacity.Settings(first["worlds"], first["horizon"], first["warmup"],
                                 first["cooldown"],
                                 None if "auto-sized" in md else first["uavs"], first["seed"],
                                 summary[0]["target"], summary[0]["max_delay"],
                                 summary[0]["resolution"])
    notes = [line[2:] for line in md.split("## Every cell")[0].splitlines()
             if line.startswith("- ")]
    capacity.write_tables(rows, summary, settings, folder, notes)


def compare_tables(folder: Path) -> None:
    """compare.csv and compare.md again, N from compare.md's title where the CSV lacks it."""
    title = (folder / "compare.md").read_text().splitlines()[0]
    rows = read_csv(folder / "compare.csv")
    found = re.search(r"N = (\d+)", title)
    if found is None and "num_uavs" not in rows[0]:
        raise ValueError(f"{folder}/compare.md's title gives no N = ... and compare.csv "
                         "no num_uavs column")
    outcomes = ("arrival_rate", "collision_rate", "breach_rate", "timeout_rate")
    for r in rows:
        r.setdefault("num_uavs", found.group(1) if found else "")
        trials = int(r["num_uavs"]) * int(r["episodes"])
        if "obstacle_rate" not in r:       # written before it was kept: every UAV ends once
            counts = sum(intervals.count_of(float(r[k]), trials) for k in outcomes)
            r["obstacle_rate"] = (trials - counts) / trials
        for k in compare_modes.RATE_COLUMNS[3:9]:
            r[k] = float(r[k])
        r.update(intervals.columns(r, trials))
    compare_modes.write_csv(folder / "compare.csv", compare_modes.RATE_COLUMNS, rows)
    (folder / "compare.md").write_text(compare_modes.markdown(rows, title))


def retable(folder: Path) -> list[str]:
    """Rewrite the tables `folder` holds; returns the names of the files rewritten."""
    written = []
    rows, figures = figure_rows(folder)
    if figures:
        notes = {f: notes_of(folder / f"{f}.md") for f in (tables.HTRANSRL, tables.NETWORKS)}
        tables.write_figures(rows, figures, folder, notes, plots=False)
        written += [f"fig{f}" if isinstance(f, int) else f for f in figures]
    if (folder / "capacity.csv").is_file():
        capacity_tables(folder)
        written.append("capacity")
    if (folder / "compare.csv").is_file():
        compare_tables(folder)
        written.append("compare")
    if not written:
        raise ValueError(f"{folder} holds no table CSV (fig4/5/6, htransrl, networks, "
                         "capacity or compare .csv)")
    return written


def main(argv: Sequence[str] | None = None) -> None:
    parser = cli.ArgumentParser(prog="mjcorridor tables", description=__doc__)
    parser.add_argument("folders", nargs="+", type=Path, help="result folders to rewrite")
    args = parser.parse_args(argv)
    for folder in args.folders:
        if not folder.is_dir():
            parser.error(f"{folder} is not a folder")
    for folder in args.folders:
        print(f"{folder}: rewrote " + ", ".join(f"{name}.md/.csv" for name in retable(folder)))
