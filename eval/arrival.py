"""The paper's figures: `python -m eval.arrival --figures 4 5 6 --out results` (or
`mjcorridor figures`).

The sweep is mjcorridor.evaluation.arrival (`--help` lists its options)."""

from mjcorridor import cli
from mjcorridor.evaluation.arrival import main

if __name__ == "__main__":
    cli.run(main)
