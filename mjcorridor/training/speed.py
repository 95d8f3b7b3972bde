"""How fast each trainer scheme trains here, side by side: env steps per second.

    python -m train.speed                          # sync, actor, data, sync-pair; 2 rounds
    python -m train.speed --schemes sync actor --rounds 3 --steps 200000

Each run is a fresh ``python -m mjcorridor train`` process of the same work (``--steps`` env
steps from the same seed; ``--corridors 4``, no validation), the schemes taken in turn,
round after round, so that a slow minute of a shared machine falls on every scheme alike.
"sync-pair" is two ``--sync`` runs at once, side by side: their sum is what two cores give
for two independent processes here, the ceiling of any scheme that shares the work of one
run between them. Printed: each run's env steps per second, then per scheme the median and
its ratio to --sync's median (with the fraction of the time the learner collected,
updated and waited in its last run). Timings of a shared machine are noisy: compare the
medians of one invocation, never runs of two.

    python -m train.speed --parts                  # what one update costs, piece by piece

--parts times, in this process alone, the pieces of one update on one rollout of a trained
policy (assets/policies/transrl-4.pt, 64 worlds x 5 UAVs of 4-corridor routes at full
difficulty: a late rollout of a run), each repeated and interleaved, medians: collecting
the rollout; --sync's update (the reference network); the fast network's gradient steps
(the actor and data schemes); the proximal pass the actor scheme adds (the log-probs and
values of the current weights, for a rollout collected one update behind). From them it
prints what a scheme could reach at most if it split that work evenly over two cores at no
cost of coordination, against --sync's collection plus update.
"""

from __future__ import annotations

import copy
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mjcorridor import cli, shipped

TRAINED = "transrl-4"
"""The shipped policy (mjcorridor.shipped) that --parts starts from."""

SCHEMES = {"sync": ["--sync"], "actor": ["--parallel", "actor"], "data": ["--parallel", "data"],
           "sync-pair": ["--sync"]}
"""The schemes' train.transrl options ("sync-pair": two such runs at once)."""
DEFAULT_SCHEMES = ("sync", "actor", "data", "sync-pair")
OWN_OPTIONS = ("--corridors", "--total-steps", "--seed", "--sync", "--parallel", "--out",
               "--validate-every", "--max-minutes", "--resume")
"""train.transrl options that the benchmark sets (or that would make runs differ in work)."""
BENCHMARK = re.compile(r"benchmark: (\d+) env steps/s .*?collection (\d+)% / update (\d+)% / "
                       r"waiting (\d+)%")


def command(scheme: str, steps: int, seed: int, out: Path, extra: list[str]) -> list[str]:
    return [sys.executable, "-m", "mjcorridor", "train", "--corridors", "4", "--total-steps",
            str(steps), "--seed", str(seed), "--validate-every", "0", "--checkpoint-every", "0",
            "--no-progress", "--no-tensorboard", *SCHEMES[scheme], "--out", str(out), *extra]


def run(commands: list[list[str]]) -> list[dict]:
    """Run the commands at once; each one's env steps/s and time split (a failed run: one
    error line naming it, its last line of output)."""
    processes = [subprocess.Popen(c, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                  text=True)
                 for c in commands]
    outputs = [p.communicate()[0] for p in processes]  # every one ends before any is read
    results = []
    for c, p, output in zip(commands, processes, outputs, strict=True):
        found = BENCHMARK.search(output)
        if p.returncode or not found:
            last = output.strip().splitlines()[-1] if output.strip() else "no output"
            raise RuntimeError(f"{' '.join(c[1:5])} ... exited with status {p.returncode}: "
                               f"{last}")
        rate, collect, update, wait = (int(x) for x in found.groups())
        results.append({"rate": rate, "split": f"{collect}/{update}/{wait}"})
    return results


def measure(schemes: list[str], rounds: int, steps: int, seed: int, extra: list[str],
            work: Path) -> dict[str, list[dict]]:
    """{scheme: one result per round} ("sync-pair": the two runs' rates summed)."""
    runs: dict[str, list[dict]] = {s: [] for s in schemes}
    for r in range(rounds):
        for scheme in schemes:
            copies = 2 if scheme == "sync-pair" else 1
            out = [work / f"{scheme.replace(' ', '')}-{r}-{i}" for i in range(copies)]
            done = run([command(scheme, steps, seed, o, extra) for o in out])
            runs[scheme].append({"rate": sum(d["rate"] for d in done), "split": done[0]["split"]})
            print(f"round {r + 1}/{rounds} {scheme:9s} " + " + ".join(
                f"{d['rate']:,}" for d in done) + " env steps/s", flush=True)
    return runs


def table(runs: dict[str, list[dict]]) -> str:
    """Markdown: per scheme its runs, median and ratio to --sync's median."""
    base = statistics.median(x["rate"] for x in runs["sync"]) if runs.get("sync") else None
    lines = ["| scheme | env steps/s per round | median | vs --sync | collect/update/wait % "
             "(last run) |", "|---|---|---|---|---|"]
    for scheme, results in runs.items():
        median = statistics.median(x["rate"] for x in results)
        ratio = f"{median / base:.2f}x" if base else "-"
        rates = ", ".join(f"{x['rate']:,}" for x in results)
        lines.append(f"| {scheme} | {rates} | {median:,.0f} | {ratio} | "
                     f"{results[-1]['split']} |")
    return "\n".join(lines)


def parts(repeats: int, seed: int) -> dict[str, float]:
    """Median seconds of each piece of one update (see the module's --parts), interleaved;
    every update starts from the same weights."""
    import torch

    from mjcorridor.training.actor import transitions
    from mjcorridor.training.options import Args
    from mjcorridor.training.transrl import Trainer, training_env_config
    from mjcorridor.transrl.checkpoint import initial_state, load_checkpoint

    torch.set_num_threads(1)
    trainers = {}
    for name, sync in (("sync", True), ("fast", False)):
        args = Args(corridors=4, seed=seed, sync=sync)  # (a Trainer writes nothing)
        trainer = Trainer(args, training_env_config(args))
        trained = load_checkpoint(shipped.path_of(TRAINED))
        trainer.net.load_state_dict(initial_state(trained, trainer.env_config))
        trainer.collector.set_zeta(1.0)
        trainers[name] = trainer
    sync, fast = trainers["sync"], trainers["fast"]
    a = sync.args
    rollout = sync.collect()
    data = {"sync": transitions(rollout, a.gamma, a.gae_lambda),
            "fast": transitions(rollout, a.gamma, a.gae_lambda, compact=True),
            "lagged": transitions(rollout, a.gamma, a.gae_lambda, compact=True, gae=False)}
    start = {k: (copy.deepcopy(t.net.state_dict()), copy.deepcopy(t.opt.state_dict()))
             for k, t in trainers.items()}

    def update(name: str) -> None:
        trainers[name].update(data[name], 0.0)
        trainers[name].net.load_state_dict(start[name][0])
        trainers[name].opt.load_state_dict(start[name][1])

    pieces = {"collection (64 worlds)": sync.collect, "--sync update": lambda: update("sync"),
              "fast gradient steps": lambda: update("fast"),
              "proximal pass": lambda: fast._proximal(data["lagged"])}
    times: dict[str, list[float]] = {k: [] for k in pieces}
    for _ in range(repeats):
        for name, piece in pieces.items():
            began = time.perf_counter()
            piece()
            times[name].append(time.perf_counter() - began)
    print(f"one rollout: {len(data['sync'])} transitions, "
          f"{a.epochs * -(-len(data['sync']) // a.minibatch_size)} gradient steps")
    return {k: statistics.median(v) for k, v in times.items()}


def parts_text(t: dict[str, float]) -> str:
    """The pieces and the even-split bounds they give (see the module's --parts)."""
    collect, sync, steps, proximal = t.values()
    lines = [f"{name:24s} {seconds:.3f} s" for name, seconds in t.items()]
    base = collect + sync
    lagged, lag_free = (collect + steps + proximal) / 2, (collect + steps) / 2
    lines += [f"--sync per update: collection + update = {base:.3f} s",
              f"all of it split evenly over 2 cores at no cost: {lagged:.3f} s with the "
              f"proximal pass ({base / lagged:.2f}x --sync), {lag_free:.3f} s without it "
              f"({base / lag_free:.2f}x)"]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict:
    parser = cli.ArgumentParser(prog="mjcorridor speed", description=__doc__)
    parser.add_argument("--schemes", nargs="+", choices=list(SCHEMES),
                        default=list(DEFAULT_SCHEMES), metavar="SCHEME",
                        help=f"which to run, in this order each round ({', '.join(SCHEMES)}; "
                             "sync-pair: two --sync runs at once)")
    parser.add_argument("--rounds", type=cli.positive_int, default=None,
                        help="runs of each scheme, taken in turn (default 2; with --parts: "
                             "repeats of each piece, default 5)")
    parser.add_argument("--steps", type=cli.positive_int, default=300_000,
                        help="env steps of every run (300k: about 1.5 minutes of --sync on "
                             "2 cores)")
    parser.add_argument("--seed", type=int, default=0, help="seed of every run")
    parser.add_argument("--parts", action="store_true",
                        help="time the pieces of one update instead (in this process; "
                             "--rounds repeats of each); see above")
    parser.add_argument("--train-options", default="", metavar="'OPTIONS'",
                        help="more train.transrl options for every run, in one quoted string "
                             "(e.g. '--num-worlds 128'; a lone flag as "
                             "--train-options=--anneal-lr)")
    args = parser.parse_args(argv)
    if len(set(args.schemes)) != len(args.schemes):
        parser.error(f"argument --schemes: a scheme is listed twice ({args.schemes})")
    extra = args.train_options.split()
    taken = sorted({o.split("=")[0] for o in extra} & set(OWN_OPTIONS))
    if taken:
        parser.error(f"argument --train-options: {', '.join(taken)} is set by train.speed "
                     f"itself (the benchmark's own: {', '.join(OWN_OPTIONS)})")
    if args.parts:
        pieces = parts(args.rounds or 5, args.seed)
        print(parts_text(pieces))
        return pieces
    with tempfile.TemporaryDirectory(prefix="mjcorridor-speed-") as work:
        try:
            runs = measure(args.schemes, args.rounds or 2, args.steps, args.seed, extra,
                           Path(work))
        except RuntimeError as err:
            parser.exit(1, f"error: {err}\n")
    print(table(runs))
    return runs
