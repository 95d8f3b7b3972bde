"""How fast each trainer scheme trains here, side by side: env steps per second.

    python -m train.speed                          # sync, actor, data, sync-pair; 2 rounds
    python -m train.speed --schemes sync actor --rounds 3 --steps 200000

Each run is a fresh ``python -m train.transrl`` process of the same work (``--steps`` env
steps from the same seed; ``--corridors 4``, no validation), the schemes taken in turn,
round after round, so that a slow minute of a shared machine falls on every scheme alike.
"sync-pair" is two ``--sync`` runs at once, side by side: their sum is what two cores give
for two independent processes here, the ceiling of any scheme that shares the work of one
run between them. Printed: each run's env steps per second, then per scheme the median and
its ratio to --sync's median (with the fraction of the time the learner collected,
updated and waited in its last run). Timings of a shared machine are noisy: compare the
medians of one invocation, never runs of two.
"""

from __future__ import annotations

import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from mjcorridor import cli

SCHEMES = {"sync": ["--sync"], "actor": ["--parallel", "actor"], "data": ["--parallel", "data"],
           "sync-pair": ["--sync"]}
"""The schemes' train.transrl options ("sync-pair": two such runs at once)."""
DEFAULT_SCHEMES = ("sync", "actor", "data", "sync-pair")
BENCHMARK = re.compile(r"benchmark: (\d+) env steps/s .*?collection (\d+)% / update (\d+)% / "
                       r"waiting (\d+)%")


def command(scheme: str, steps: int, seed: int, out: Path, extra: list[str]) -> list[str]:
    return [sys.executable, "-m", "train.transrl", "--corridors", "4", "--total-steps",
            str(steps), "--seed", str(seed), "--validate-every", "0", "--checkpoint-every", "0",
            "--no-progress", "--no-tensorboard", *SCHEMES[scheme], "--out", str(out), *extra]


def run(commands: list[list[str]]) -> list[dict]:
    """Run the commands at once; each one's env steps/s and time split (a failed run: one
    error line naming it, its last line of output)."""
    processes = [subprocess.Popen(c, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                  text=True, cwd=Path(__file__).resolve().parents[1])
                 for c in commands]
    results = []
    for c, p in zip(commands, processes, strict=True):
        output = p.communicate()[0]
        found = BENCHMARK.search(output)
        if p.returncode or not found:
            last = output.strip().splitlines()[-1] if output.strip() else "no output"
            raise RuntimeError(f"{' '.join(c[1:4])} ... exited with status {p.returncode}: "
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


def main(argv: list[str] | None = None) -> dict[str, list[dict]]:
    parser = cli.ArgumentParser(prog="python -m train.speed", description=__doc__)
    parser.add_argument("--schemes", nargs="+", choices=list(SCHEMES),
                        default=list(DEFAULT_SCHEMES), metavar="SCHEME",
                        help=f"which to run, in this order each round ({', '.join(SCHEMES)}; "
                             "sync-pair: two --sync runs at once)")
    parser.add_argument("--rounds", type=cli.positive_int, default=2,
                        help="runs of each scheme, taken in turn")
    parser.add_argument("--steps", type=cli.positive_int, default=300_000,
                        help="env steps of every run (300k: about 1.5 minutes of --sync on "
                             "2 cores)")
    parser.add_argument("--seed", type=int, default=0, help="seed of every run")
    parser.add_argument("--train-options", default="", metavar="'OPTIONS'",
                        help="more train.transrl options for every run, in one quoted string "
                             "(e.g. '--num-worlds 128')")
    args = parser.parse_args(argv)
    if len(set(args.schemes)) != len(args.schemes):
        parser.error(f"argument --schemes: a scheme is listed twice ({args.schemes})")
    with tempfile.TemporaryDirectory(prefix="mjcorridor-speed-") as work:
        try:
            runs = measure(args.schemes, args.rounds, args.steps, args.seed,
                           args.train_options.split(), Path(work))
        except RuntimeError as err:
            parser.exit(1, f"error: {err}\n")
    print(table(runs))
    return runs


if __name__ == "__main__":
    cli.run(main)
