"""A corridor's capacity: `python -m eval.capacity --routes cttc` (or `mjcorridor capacity`).

The sweep is mjcorridor.evaluation.capacity (`--help` lists its options)."""

from mjcorridor import cli
from mjcorridor.evaluation.capacity import main

if __name__ == "__main__":
    cli.run(main)
