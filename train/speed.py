"""The trainer schemes' env steps per second side by side: `python -m train.speed` (or
`mjcorridor speed`).

The benchmark is mjcorridor.training.speed (`--help` lists its options)."""

from mjcorridor import cli
from mjcorridor.training.speed import main

if __name__ == "__main__":
    cli.run(main)
