"""The safety filter's measured runs (results/safety/): `python -m eval.safety` (or
`mjcorridor safety`), each policy with and without the filter on the same episodes.

The runs are mjcorridor.evaluation.safety_runs (`--help` lists its options; `--sweep N ...`
measures arrival and violations against N, with and without the filter)."""

from mjcorridor import cli
from mjcorridor.evaluation.safety_runs import main

if __name__ == "__main__":
    cli.run(main)
