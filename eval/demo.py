"""The main job: `python -m eval.demo` (or `mjcorridor demo`).

The demo is mjcorridor.evaluation.demo (`--help` lists its options)."""

from mjcorridor import cli
from mjcorridor.evaluation.demo import main

if __name__ == "__main__":
    cli.run(main)
