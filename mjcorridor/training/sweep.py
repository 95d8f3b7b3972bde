"""Train several TransRL runs in parallel as Ray tasks: every seed x every corridor count.

    python -m train.sweep --seeds 0 1 2 --corridors 1 2 --total-steps 200000 --out runs/sweep

Each run is ``train.transrl.main(Args(...))`` in its own Ray task (2 CPUs: the learner and
its partner or actor process, torch threads 1 each; 1 CPU with --sync; with --device cuda also
--gpus-per-run of a GPU), writing to OUT/transrl-{n}_seed{s}/:
checkpoints/, progress.csv, TensorBoard events, fig3.png and train.log (its console output).
After training, a task evaluates its final policy on --eval-episodes test routes of its n.
The driver alone writes OUT/<run>/result.json (atomically) as each run finishes, then prints
the summary table and writes it as OUT/summary.md and OUT/summary.csv: test_arrival (per-UAV
arrival rate of the final policy on test routes), train_arrival (over the curriculum's last
window of training episodes, at complexity zeta), steps (env steps trained), wall_s (the
task's wall time, training and evaluation), env_steps_per_s and the final checkpoint.

A rerun skips the runs whose result.json has the same settings, and a run without one
resumes from its last checkpoint (as does a task that Ray retries after its worker died).
Every trainer option (python -m train.transrl --help) is passed to all runs, except --seed,
--corridors, --out, --threads, --progress and --resume, which the sweep sets.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import os
import time
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import torch

from mjcorridor import cli
from mjcorridor.training.options import RESUME_OVERRIDES, Args, add_arguments, check_args
from mjcorridor.training.transrl import main
from mjcorridor.transrl.checkpoint import load_checkpoint

SWEEP_SET = ("seed", "corridors", "out", "threads", "progress", "resume")
COLUMNS = ("run", "corridors", "seed", "test_arrival", "train_arrival", "zeta", "steps",
           "wall_s", "env_steps_per_s", "checkpoint")


def run_name(args: Args) -> str:
    """A run's label: the name of its folder, transrl-{n}_seed{s}."""
    return Path(args.out).name


def settings(args: Args) -> dict:
    """The options that make two runs the same run (what resuming keeps)."""
    return {k: v for k, v in dataclasses.asdict(args).items() if k not in RESUME_OVERRIDES}


def request(args: Args) -> dict:
    """The settings and the training length: what makes a finished run the one asked for."""
    length = ("total_steps", "max_minutes")
    return {k: v for k, v in dataclasses.asdict(args).items()
            if k not in RESUME_OVERRIDES or k in length}


def resume_point(args: Args) -> str | None:
    """The newest checkpoint of a run folder, if it holds the same run (ValueError
    naming the first differing option otherwise)."""
    folder = Path(args.out) / "checkpoints"
    found = sorted(folder.glob("update_*.pt")) + sorted(folder.glob("final.pt"))
    if not found:
        return None
    theirs = settings(Args(**load_checkpoint(found[-1])["args"]))
    for key, value in settings(args).items():
        if theirs[key] != value:
            raise ValueError(f"{args.out} holds a run with {key}={theirs[key]!r}, not "
                             f"{value!r}: use another --out")
    return str(found[-1])


def train_run(args: Args, eval_episodes: int) -> dict:
    """The task: one training run (resumed from its last checkpoint if there is one), then
    the test arrival rate of its final policy. Console output goes to OUT/train.log."""
    import mjcorridor as mjc

    torch.set_num_threads(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    resume = resume_point(args)  # no checkpoint yet: what a killed start left is replaced
    args = dataclasses.replace(args, resume=resume, overwrite=resume is None)
    start = time.perf_counter()
    with (out / "train.log").open("a") as log, redirect_stdout(log), redirect_stderr(log):
        result = main(args)
        test = float("nan")
        if eval_episodes:
            test = mjc.evaluate(mjc.load_policy(result["checkpoint"]), route=args.corridors,
                                num_uavs=args.num_uavs, episodes=eval_episodes,
                                seed=args.seed, test=True).arrival_rate
    return {"run": out.name, "corridors": args.corridors, "seed": args.seed,
            "test_arrival": test, "train_arrival": result["window_arrival"],
            "zeta": result["zeta"], "steps": result["global_step"],
            "wall_s": time.perf_counter() - start,
            "env_steps_per_s": result["env_steps_per_s"], "checkpoint": result["checkpoint"],
            "request": request(args), "eval_episodes": eval_episodes}


def write_json(path: Path, data: dict) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=1))
    os.replace(tmp, path)


def write_summary(rows: list[dict], out: Path) -> str:
    """OUT/summary.csv and OUT/summary.md (one row per run, sorted); returns the Markdown."""
    rows = sorted(rows, key=lambda r: (r["corridors"], r["seed"]))
    with (out / "summary.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    fmt = {"test_arrival": "{:.3f}", "train_arrival": "{:.3f}", "zeta": "{:.1f}",
           "wall_s": "{:.0f}", "env_steps_per_s": "{:.0f}"}
    lines = ["| " + " | ".join(COLUMNS) + " |", "|---" * len(COLUMNS) + "|"]
    lines += ["| " + " | ".join(fmt.get(c, "{}").format(r[c]) for c in COLUMNS) + " |"
              for r in rows]
    text = "\n".join(lines) + "\n"
    (out / "summary.md").write_text(text)
    return text


def plan(opts: argparse.Namespace, common: dict) -> list[Args]:
    return [Args(**common, seed=s, corridors=n, threads=1, progress=False,
                 out=str(opts.out / f"transrl-{n}_seed{s}"))
            for n in opts.corridors for s in opts.seeds]


def finished(args: Args, eval_episodes: int) -> dict | None:
    """The stored result of a run with exactly these settings, if there is one."""
    path = Path(args.out) / "result.json"
    if not path.exists():
        return None
    row = json.loads(path.read_text())
    same = row["request"] == request(args) and row["eval_episodes"] == eval_episodes
    return row if same else None


def sweep(runs: list[Args], opts: argparse.Namespace) -> tuple[list[dict], str | None]:
    """Train the runs not finished yet as Ray tasks; returns every finished run's row and
    None or a one-line error naming the runs that failed."""
    from mjcorridor.evaluation.ray_backend import cluster, failure_message, ray, run_tasks

    rows = {run_name(a): row for a in runs if (row := finished(a, opts.eval_episodes))}
    todo = [a for a in runs if run_name(a) not in rows]
    print(f"{len(runs)} runs, {len(rows)} already done, {len(todo)} to train")
    if not todo:
        return list(rows.values()), None

    def store(name: str, row: dict) -> None:
        (opts.out / name).mkdir(parents=True, exist_ok=True)
        write_json(opts.out / name / "result.json", row)
        rows[name] = row

    gpus = opts.gpus_per_run if opts.gpus_per_run is not None else float(
        todo[0].device.startswith("cuda"))
    with cluster(opts.ray, opts.workers):
        if gpus and ray.cluster_resources().get("GPU", 0.0) < gpus:  # the tasks would wait
            return list(rows.values()), (f"error: --device {todo[0].device} needs {gpus:g} "
                                         "GPU per run and the Ray cluster has "
                                         f"{ray.cluster_resources().get('GPU', 0.0):g}")
        cpus = 1 if todo[0].sync else 2  # the learner, and its second process unless --sync
        if ray.cluster_resources().get("CPU", 0.0) < cpus:
            return list(rows.values()), (f"error: a run takes {cpus} CPUs (--sync: 1) and the "
                                         "Ray cluster has "
                                         f"{ray.cluster_resources().get('CPU', 0.0):g}")
        failed = run_tasks(train_run, {run_name(a): (a, opts.eval_episodes) for a in todo},
                           store, "runs", "run", num_gpus=gpus, num_cpus=cpus)
    return list(rows.values()), failure_message(failed, len(todo), "runs") if failed else None


def parse(argv: list[str] | None = None) -> tuple[argparse.Namespace, dict]:
    """The sweep's own options and the trainer options common to every run (a bad one:
    one ``error:`` line, exit status 2)."""
    parser = cli.ArgumentParser(prog="mjcorridor sweep", description=__doc__)
    parser.add_argument("--seeds", type=cli.non_negative_int, nargs="+", default=[0],
                        help="training seeds; one run per seed and corridor count")
    parser.add_argument("--corridors", type=cli.positive_int, nargs="+", default=[4],
                        help="n of TransRL-n, one run per n and seed")
    parser.add_argument("--out", type=Path, default=Path("runs/sweep"),
                        help="sweep folder: one subfolder per run, summary.md, summary.csv")
    parser.add_argument("--ray", default="local", metavar="ADDRESS",
                        help="Ray cluster to run on (auto, or the head node's host:port); "
                             "local: start a local cluster of --workers CPUs")
    parser.add_argument("--workers", type=cli.positive_int, default=os.cpu_count() or 1,
                        help="CPUs of the local Ray cluster (a run takes two, one with "
                             "--sync)")
    parser.add_argument("--gpus-per-run", type=cli.non_negative_float, default=None,
                        help="GPU share of each run (0.25: four runs per GPU); default 1 "
                             "with --device cuda, else 0")
    parser.add_argument("--eval-episodes", type=cli.non_negative_int, default=200,
                        help="test episodes for each final policy's test_arrival (0: skip)")
    add_arguments(parser.add_argument_group("trainer options (the same for every run)"),
                  skip=SWEEP_SET)
    opts = parser.parse_args(argv)
    for name in ("seeds", "corridors"):
        values = getattr(opts, name)
        if len(set(values)) < len(values):
            twice = next(v for v in values if values.count(v) > 1)
            parser.error(f"--{name} lists {twice} twice (each run has its own folder)")
    opts.out = opts.out.resolve()  # the tasks' working folder is not the driver's
    names = {f.name for f in dataclasses.fields(Args)} - set(SWEEP_SET)
    return opts, {k: v for k, v in vars(opts).items() if k in names}


def cli_main(argv: list[str] | None = None) -> list[dict]:
    """Run the sweep; print and write the summary. A bad option (here or in check_args)
    raises ValueError (one error line and exit status 2 under cli.run); failed runs exit
    with status 1 and one line naming them."""
    opts, common = parse(argv)
    runs = plan(opts, common)
    for args in runs:  # the device is checked where the run lands, not on the driver
        check_args(dataclasses.replace(args, device="cpu"))
    from mjcorridor.evaluation import ray_backend  # noqa: F401  (no Ray: one error line, before any work)

    rows, error = sweep(runs, opts)
    if rows:
        print(write_summary(rows, opts.out), end="")
        print(f"summary in {opts.out}/summary.md and summary.csv")
    if error:
        raise SystemExit(error)
    return rows
