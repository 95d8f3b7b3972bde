"""Ray helpers of the sweeps: a local or existing Ray cluster runs the work as tasks.

Generic: the callers (``python -m eval.arrival --ray``, ``python -m train.sweep``) pass
their own task functions; this module imports nothing from them. Only the driver writes
files; a task returns its result and never touches the output folder, so a task that dies
or raises leaves nothing half-written. Importing this module without Ray installed prints
one ``error:`` line and exits with status 2: import it only when Ray is asked for.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Callable, Hashable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path

from tqdm.auto import tqdm

from mjcorridor import cli

try:
    import ray
except ImportError:  # the optional [distributed] extra
    cli.fail("--ray needs Ray: pip install -e '.[distributed]'")

ROOT = Path(__file__).resolve().parents[2]
"""The folder holding the mjcorridor package (a checkout, or site-packages)."""
LOCAL = "local"  # Ray's own name for "start a new cluster on this machine"
# A task is rerun this many times when its worker process or node dies (system failure),
# and when it raises one of RETRY_EXCEPTIONS (transient: I/O, memory); any other exception
# is a bug or a bad input that would only fail again, so it is reported at once.
MAX_RETRIES = 3
RETRY_EXCEPTIONS = [OSError, MemoryError]
TASK_OPTIONS = {"num_cpus": 1, "max_retries": MAX_RETRIES, "retry_exceptions": RETRY_EXCEPTIONS}


def check_reachable(address: str, timeout: float = 5.0) -> None:
    """ValueError (one line) when a head node's host:port (or ray://host:port) takes no
    connection within `timeout` seconds: ray.init would retry for minutes without a word.
    "auto" and "local" are Ray's to resolve."""
    if address in (LOCAL, "auto"):
        return
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not port.isdigit():
        raise ValueError(f"--ray address must be auto, local or HOST:PORT, got {address!r}")
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as err:
        raise ValueError(f"cannot reach the Ray cluster at {address}: "
                         f"{err.strerror or type(err).__name__}") from None


@contextmanager
def cluster(address: str, num_cpus: int) -> Iterator[None]:
    """Connect to the Ray cluster at address (auto, or the head node's host:port), or start
    a local one with num_cpus CPUs when address is LOCAL; shut Ray down on exit if this call
    initialised it. Workers import mjcorridor from ROOT (every node needs it at that
    path: a shared disk or the same image). An already initialised Ray (e.g. a test's
    cluster) is used as it is."""
    if ray.is_initialized():
        yield
        return
    check_reachable(address)
    runtime_env = {"env_vars": {"PYTHONPATH": os.pathsep.join(
        p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p)}}
    # address="local" starts a new cluster even where `ray start` already runs one here
    extra = {"num_cpus": num_cpus, "include_dashboard": False} if address == LOCAL else {}
    ray.init(address=address, runtime_env=runtime_env, **extra)
    try:
        yield
    finally:
        ray.shutdown()


def describe(err: BaseException) -> str:
    """One line for a failed task: the original exception when the task raised."""
    cause = err.cause if isinstance(err, ray.exceptions.RayTaskError) and err.cause else err
    text = str(cause).strip().splitlines()
    return f"{type(cause).__name__}: {text[-1] if text else ''}".rstrip(": ")


def gather(tasks: dict, on_result: Callable[[object, object], None], desc: str,
           unit: str) -> dict[object, str]:
    """Wait for every task {ObjectRef: label}; call on_result(label, value) as each one
    finishes (in the driver, in completion order). Returns {label: one-line error} of the
    tasks that failed after their retries; the others' results are all delivered."""
    pending, failed = list(tasks), {}
    with tqdm(total=len(pending), desc=desc, unit=unit) as bar:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            label = tasks[done[0]]
            try:
                value = ray.get(done[0])
            except ray.exceptions.RayError as err:
                failed[label] = describe(err)
            else:
                on_result(label, value)
            bar.update()
    return failed


def failure_message(failed: dict[str, str], total: int, what: str) -> str:
    """'error: 3 of 13 cells failed: A, B (Error: why); C (Other: why)' on one line: the
    failed labels grouped by their error."""
    by_error: dict[str, list[str]] = {}
    for label, why in sorted(failed.items()):
        by_error.setdefault(why, []).append(label)
    listed = "; ".join(f"{', '.join(labels)} ({why})" for why, labels in by_error.items())
    return f"error: {len(failed)} of {total} {what} failed: {listed}"


def run_tasks(fn: Callable, calls: Mapping[Hashable, tuple],
              on_result: Callable[[object, object], None], desc: str, unit: str,
              **options) -> dict[object, str]:
    """Run fn(*args) as one Ray task per {label: args} of calls (TASK_OPTIONS, updated
    with options, e.g. num_gpus) on the current cluster (see `cluster`) and `gather` them:
    on_result(label, value) as each one finishes; returns {label: one-line error} of those
    that failed. fn must be importable by the workers (a module-level function)."""
    task = ray.remote(**{**TASK_OPTIONS, **options})(fn)
    refs = {task.remote(*args): label for label, args in calls.items()}
    return gather(refs, on_result, desc, unit)
