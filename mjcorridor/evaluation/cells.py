"""The cell machinery of the evaluation sweeps (``eval.arrival``, ``eval.capacity``).

A sweep is a set of *cells*, each computed on its own and written as one JSON file
``OUT/cells/KEY.json`` (temp file + rename, so a cell is never half-written) as soon as its
result arrives; a rerun skips the keys already there, so an interrupted sweep resumes.
Each row keeps a *fingerprint* of what its result depends on beyond its key (the policy
file's bytes, the scenario or env config): a rerun recomputes a cell whose fingerprint
differs (the policy file or the scenario changed since), so a table never mixes results
of an old policy with a new one. Rows written before fingerprints existed are kept, and
counted. Cells run in worker processes (``run_local``) or as Ray tasks (``run_ray``, helpers in
mjcorridor/evaluation/ray_backend.py); only this process writes files.
"""

from __future__ import annotations

import argparse
import functools
import hashlib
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


@functools.cache
def _digest(path: str, stat: tuple[int, int]) -> bytes:
    """(stat, the file's mtime and size, is in the cache key: a rewritten file is read again)"""
    return hashlib.sha256(Path(path).read_bytes()).digest()


def _file_digest(path: str) -> bytes:
    info = os.stat(path)
    return _digest(str(Path(path).resolve()), (info.st_mtime_ns, info.st_size))


def fingerprint(source: str, *parts: object) -> str:
    """16 hex digits of what a cell's result depends on beyond its key: the policy
    (`source`: the checkpoint file, by its bytes; "scripted" for the baseline) and the
    reprs of `parts` (the scenario or env config the cell flies in)."""
    h = hashlib.sha256(b"scripted" if source == "scripted" else _file_digest(source))
    for part in parts:
        h.update(repr(part).encode())
    return h.hexdigest()[:16]


def stale(row: Mapping, expected: str) -> bool:
    """A row written with another fingerprint (rows without one, written before
    fingerprints were kept, are not: they are kept as they are)."""
    return row.get("fingerprint") is not None and row["fingerprint"] != expected


def unfingerprinted_note(count: int, out: Path) -> str | None:
    """The line that says how many cells of a sweep carry no fingerprint, if any."""
    if not count:
        return None
    cells, have = ("cells", "have") if count > 1 else ("cell", "has")
    return (f"note: {count} {cells} in {out}/cells {have} no fingerprint (written before "
            "fingerprints were kept), used as written; delete a cell's file to recompute it "
            "with the current policy and scenario")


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
    from mjcorridor.evaluation.ray_backend import cluster, failure_message, run_tasks

    with cluster(address, workers):
        failed = run_tasks(fn, calls, on_result, desc, unit)
    return failure_message(failed, len(calls), desc) if failed else None
