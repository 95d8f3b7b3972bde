"""BenchMARL on mjcorridor: `python -m train.benchmarl algorithm=mappo task=mjcorridor/cttc`
(or `mjcorridor benchmarl ...`; the [torchrl] extra). A run stops after 30 minutes unless
`time_limit=MINUTES` (or `time_limit=null`) says otherwise.

The tasks, the Hydra entry point and the policy adapter are mjcorridor.training.benchmarl
(`--help` lists the options)."""

from mjcorridor.training.benchmarl import main

if __name__ == "__main__":
    main()
