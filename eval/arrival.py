"""The paper's figures: `python -m eval.arrival --figures 6 --policy mine=PATH.pt` (or
`mjcorridor figures`), written to out/figures; `--out results` rewrites the shipped ones.

The sweep is mjcorridor.evaluation.arrival (`--help` lists its options)."""

from mjcorridor import cli
from mjcorridor.evaluation.arrival import main

if __name__ == "__main__":
    cli.run(main)
