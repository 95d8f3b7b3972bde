"""The paper's evaluation protocol (section IV.B, docs/design.md section 8) as tables and plots.

    python -m eval.arrival --figures 4 5 6 --episodes 2000 --out results

Fig. 4: each TransRL-n on random test routes of n corridors, N = 2..10 UAVs.
Fig. 5: N = 5 on random test routes of 1..4 corridors, every model.
Fig. 6: the route cttc, N = 2..10, every model, with the reference implementation's numbers.
The scripted baseline is a row everywhere. Per-UAV arrival rate, deterministic policies.

Each cell (figure, model, route, N) is written on its own as JSON under OUT/cells/ (temp
file + rename, so a cell is never half-written); a rerun skips the cells already there, so
an interrupted sweep resumes. Cells run in parallel worker processes, or with
``--ray [ADDRESS]`` as tasks on a Ray cluster (helpers in eval/ray_backend.py). The
tables (OUT/fig{4,5,6}.csv and .md) and plots (OUT/fig{4,5,6}.png) are rebuilt from all
cells.
"""

from __future__ import annotations

import json
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from pathlib import Path

from tqdm.auto import tqdm

from eval.tables import write_figures
from mjcorridor import cli

ROOT = Path(__file__).resolve().parents[1]
POLICY_DIR = ROOT / "assets" / "policies"
UAV_COUNTS = tuple(range(2, 11))
CORRIDOR_COUNTS = (1, 2, 3, 4)


@dataclass(frozen=True)
class Cell:
    figure: int
    model: str
    route: str          # letters, or a corridor count for random routes
    num_uavs: int
    episodes: int
    seed: int

    @property
    def key(self) -> str:
        return (f"fig{self.figure}_{self.model}_{self.route}_n{self.num_uavs}"
                f"_e{self.episodes}_s{self.seed}")


def available_models(policy_dir: Path, wanted: list[str] | None) -> dict[str, str]:
    """{label: 'scripted' or checkpoint path} for the scripted baseline and shipped policies."""
    models = {"scripted": "scripted"}
    for n in CORRIDOR_COUNTS:
        path = policy_dir / f"transrl-{n}.pt"
        if path.exists():
            models[f"TransRL-{n}"] = str(path)
    if wanted:
        unknown = [m for m in wanted if m not in models]
        if unknown:
            raise ValueError(f"model {unknown[0]!r} not found (have: {', '.join(models)})")
        models = {m: models[m] for m in wanted}
    return models


def plan(figures: list[int], models: dict[str, str], episodes: int, seed: int) -> list[Cell]:
    cells = []
    for model in models:
        trained_on = int(model.split("-")[1]) if model.startswith("TransRL-") else None
        if 4 in figures:
            for n in ([trained_on] if trained_on else CORRIDOR_COUNTS):
                cells += [Cell(4, model, str(n), u, episodes, seed) for u in UAV_COUNTS]
        if 5 in figures:
            cells += [Cell(5, model, str(n), 5, episodes, seed) for n in CORRIDOR_COUNTS]
        if 6 in figures:
            cells += [Cell(6, model, "cttc", u, episodes, seed) for u in UAV_COUNTS]
    return cells


_POLICIES: dict[str, object] = {}


def run_cell(cell: Cell, source: str) -> dict:
    """Evaluate one cell (in a worker process); returns its row."""
    import torch

    import mjcorridor as mjc

    torch.set_num_threads(1)
    if source not in _POLICIES:
        _POLICIES[source] = (mjc.ScriptedPolicy() if source == "scripted"
                             else mjc.load_policy(source))
    route = int(cell.route) if cell.route.isdigit() else cell.route
    result = mjc.evaluate(_POLICIES[source], route=route, num_uavs=cell.num_uavs,
                          episodes=cell.episodes, seed=cell.seed, test=True)
    return {**asdict(cell), **{k: v for k, v in result.as_dict().items() if k.endswith(
        ("rate", "time"))}}


def write_cell(out: Path, cell: Cell, row: dict) -> None:
    path = out / "cells" / f"{cell.key}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(row, indent=1))
    os.replace(tmp, path)


def load_cells(out: Path) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted((out / "cells").glob("*.json"))]


def run_local(todo: list[Cell], models: dict[str, str], out: Path, workers: int) -> None:
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(run_cell, c, models[c.model]): c for c in todo}
        for future in tqdm(as_completed(futures), total=len(futures), desc="cells",
                           unit="cell"):
            write_cell(out, futures[future], future.result())


def evaluate_task(fields: dict, source: str) -> dict:
    """The Ray task: evaluate one cell (given as plain fields, so any worker rebuilds it)."""
    return run_cell(Cell(**fields), source)


def run_ray(todo: list[Cell], models: dict[str, str], out: Path, workers: int,
            address: str) -> str | None:
    """Evaluate the cells as Ray tasks on the cluster at address (LOCAL: a new one with
    `workers` CPUs); the driver writes each cell as it arrives, as run_local does. Returns
    None, or a one-line error naming the cells that failed (all the others are written)."""
    from eval.ray_backend import cluster, failure_message, run_tasks

    by_key = {c.key: c for c in todo}
    with cluster(address, workers):
        failed = run_tasks(evaluate_task, {c.key: (asdict(c), models[c.model]) for c in todo},
                           lambda key, row: write_cell(out, by_key[key], row), "cells", "cell")
    return failure_message(failed, len(todo), "cells") if failed else None


def main(argv: list[str] | None = None) -> Path:
    parser = cli.ArgumentParser(prog="python -m eval.arrival", description=__doc__)
    parser.add_argument("--figures", type=int, nargs="+", choices=(4, 5, 6), default=[4, 5, 6],
                        help="which of the paper's figures to compute")
    parser.add_argument("--episodes", type=cli.positive_int, default=2000,
                        help="episodes per cell")
    parser.add_argument("--seed", type=int, default=0, help="evaluation seed of every cell")
    parser.add_argument("--models", nargs="+", default=None,
                        help="subset of models (scripted, TransRL-1..4); default: all found")
    parser.add_argument("--policies", type=Path, default=POLICY_DIR,
                        help="folder holding transrl-{1,2,3,4}.pt")
    parser.add_argument("--workers", type=cli.positive_int, default=os.cpu_count() or 1,
                        help="parallel worker processes (with --ray alone: CPUs of the local "
                             "Ray cluster)")
    parser.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                        help="run the cells as Ray tasks: alone, on a new local cluster; with "
                             "an address (auto, or the head node's host:port), on that cluster "
                             "(needs the [distributed] extra)")
    parser.add_argument("--out", type=Path, default=ROOT / "results", help="output folder")
    args = parser.parse_args(argv)
    if not args.policies.is_dir():
        parser.error(f"--policies {args.policies} is not a folder")
    if args.ray is not None:
        from eval import ray_backend  # noqa: F401  (no Ray: one error line, before any work)
    models = available_models(args.policies, args.models)
    cells = plan(args.figures, models, args.episodes, args.seed)
    done = {row_key(r) for r in load_cells(args.out)} if (args.out / "cells").exists() else set()
    todo = [c for c in cells if c.key not in done]
    where = {None: f"{args.workers} workers", "local": f"a local Ray cluster of {args.workers} "
             "CPUs"}.get(args.ray, f"the Ray cluster at {args.ray}")
    print(f"{len(cells)} cells, {len(cells) - len(todo)} already done, {len(todo)} to run "
          f"on {where}")
    error = None
    if todo and args.ray is None:
        run_local(todo, models, args.out, args.workers)
    elif todo:
        error = run_ray(todo, models, args.out, args.workers, args.ray)
    write_figures(load_cells(args.out), args.figures, args.out)
    print(f"tables and plots in {args.out}/")
    if error:
        raise SystemExit(error)
    return args.out


def row_key(row: dict) -> str:
    return Cell(**{k: row[k] for k in Cell.__dataclass_fields__}).key


if __name__ == "__main__":
    cli.run(main)
