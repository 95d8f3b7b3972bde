"""Train TransRL: `python -m train.transrl --corridors 4 --out runs/transrl-4` (or
`mjcorridor train`).

The trainer is mjcorridor.training.transrl (Trainer, main(Args)); its options are
mjcorridor.training.options (`--help` lists them)."""

from mjcorridor import cli
from mjcorridor.training.transrl import cli_main

if __name__ == "__main__":
    cli.run(cli_main)
