"""The cell machinery of the evaluation sweeps (``eval.arrival``, ``eval.capacity``).

A sweep is a set of *cells*, each computed on its own and written as one JSON file
``OUT/cells/KEY.json`` (temp file + rename, so a cell is never half-written) as soon as its
result arrives; a rerun skips the keys already there, so an interrupted sweep resumes.
Cells run in worker processes (``run_local``) or as Ray tasks (``run_ray``, helpers in
eval/ray_backend.py); only this process writes files.
"""

from __future__ import annotations

import argparse
import json
import os
from collections.abc import Callable, Hashable, Mapping
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from tqdm.auto import tqdm

from mjcorridor import cli


def add_parallel_options(parser: argparse.ArgumentParser) -> None:
    """The --workers and --ray options of every cell sweep."""
    parser.add_argument("--workers", type=cli.positive_int, default=os.cpu_count() or 1,
                        help="parallel worker processes (with --ray alone: CPUs of the local "
                             "Ray cluster)")
    parser.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                        help="run the cells as Ray tasks: alone, on a new local cluster; with "
                             "an address (auto, or the head node's host:port), on that cluster "
                             "(needs the [distributed] extra)")


def write_cell(out: Path, key: str, row: dict) -> None:
    """Write one cell's row as OUT/cells/KEY.json, atomically."""
    path = out / "cells" / f"{key}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(row, indent=1))
    os.replace(tmp, path)


def load_cells(out: Path) -> list[dict]:
    """Every cell row under OUT/cells/, in file name order (none: an empty list)."""
    return [json.loads(p.read_text()) for p in sorted((out / "cells").glob("*.json"))]


def run_local(fn: Callable, calls: Mapping[Hashable, tuple],
              on_result: Callable[[Hashable, object], None], workers: int,
              desc: str = "cells", unit: str = "cell") -> None:
    """fn(*args) for each {label: args} of calls in `workers` processes, with a progress
    bar; on_result(label, value) here as each one finishes. fn must be importable (a
    module-level function)."""
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(fn, *args): label for label, args in calls.items()}
        for future in tqdm(as_completed(futures), total=len(futures), desc=desc, unit=unit):
            on_result(futures[future], future.result())


def run_ray(fn: Callable, calls: Mapping[Hashable, tuple],
            on_result: Callable[[Hashable, object], None], workers: int, address: str,
            desc: str = "cells", unit: str = "cell") -> str | None:
    """The same as Ray tasks on the cluster at `address` (LOCAL: a new one with `workers`
    CPUs). Returns None, or a one-line error naming the calls that failed (the results of
    all the others are delivered)."""
    from eval.ray_backend import cluster, failure_message, run_tasks

    with cluster(address, workers):
        failed = run_tasks(fn, calls, on_result, desc, unit)
    return failure_message(failed, len(calls), desc) if failed else None
