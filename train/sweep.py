"""Several TransRL runs, one per seed and corridor count: `python -m train.sweep --seeds 0 1`
(or `mjcorridor sweep`).

The sweep is mjcorridor.training.sweep (`--help` lists its options)."""

from mjcorridor import cli
from mjcorridor.training.sweep import cli_main

if __name__ == "__main__":
    cli.run(cli_main)
