"""Kinematic against physics mode: `python -m eval.compare_modes` (or `mjcorridor compare`).

The comparison is mjcorridor.evaluation.compare_modes (`--help` lists its options)."""

from mjcorridor import cli
from mjcorridor.evaluation.compare_modes import main

if __name__ == "__main__":
    cli.run(main)
