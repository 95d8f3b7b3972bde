"""The ``mjcorridor`` command: one subcommand per job, each the command line of its module
given the remaining arguments (``mjcorridor train --help`` is the trainer's help).

    mjcorridor demo --episodes 20 --no-video
    mjcorridor evaluate --policy transrl-4 --route cttc --uavs 5 --episodes 200
    mjcorridor train --corridors 4 --out runs/transrl-4

Works from any directory after ``pip install .``; the modules are imported only when their
subcommand runs, so ``mjcorridor --help`` and a subcommand's errors come at once.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence

from . import __version__, cli

COMMANDS = {
    "demo": ("mjcorridor.evaluation.demo", "main", "the main job: evaluate and render TransRL-4"),
    "evaluate": ("mjcorridor.evaluation.cli_evaluate", "main",
                 "one policy on a route, scenario or network: the outcome rates"),
    "figures": ("mjcorridor.evaluation.arrival", "main",
                "the paper's arrival-rate figures (Fig. 4/5/6, htransrl, networks)"),
    "capacity": ("mjcorridor.evaluation.capacity", "main", "a corridor's capacity sweep"),
    "net-city": ("mjcorridor.evaluation.city", "main",
                 "the net-city figure: arrival and violations at N = 40, 60, 100 airborne"),
    "safety": ("mjcorridor.evaluation.safety_runs", "main",
               "the safety filter's runs: policies with and without it, same episodes"),
    "weather": ("mjcorridor.evaluation.weather_runs", "main",
                "the weather robustness figure: arrival and violations against turbulence "
                "and gusts"),
    "compare": ("mjcorridor.evaluation.compare_modes", "main",
                "kinematic against physics mode, one policy"),
    "tables": ("mjcorridor.evaluation.retable", "main",
               "rewrite result folders' tables from their CSVs, with the 95% intervals"),
    "render": ("mjcorridor.evaluation.render_rollout", "main",
               "render one rollout to an MP4 and a PNG still"),
    "train": ("mjcorridor.training.transrl", "cli_main", "train TransRL"),
    "clone": ("mjcorridor.training.clone", "main",
              "a TransRL-G warm start: the scripted controller cloned on the mixture (DAgger)"),
    "sweep": ("mjcorridor.training.sweep", "cli_main", "several training runs (seeds x routes)"),
    "speed": ("mjcorridor.training.speed", "main", "the trainer schemes' env steps/s"),
    "benchmarl": ("mjcorridor.training.benchmarl", "main",
                  "BenchMARL on mjcorridor (the [torchrl] extra; Hydra options)"),
    "scene": ("mjcorridor.scene.__main__", "run", "build, check, regenerate or view scene files"),
    "view": ("mjcorridor.scene.__main__", "run",
             "a scene file in MuJoCo's viewer (= scene view; needs a display)"),
    "bench": ("mjcorridor.bench", "main", "the simulator's throughput, both modes"),
}
"""{subcommand: (module, function, what it does)}."""
OWN_RUNNER = ("benchmarl", "scene", "view")
"""Subcommands whose function handles its own errors and exit status (the others run under
cli.run)."""


def usage() -> str:
    width = max(map(len, COMMANDS))
    lines = [f"usage: mjcorridor COMMAND [ARGS ...]   (mjcorridor {__version__})", "",
             "commands (mjcorridor COMMAND --help for each one's options):"]
    lines += [f"  {name:<{width}}  {what}" for name, (_, _, what) in COMMANDS.items()]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> None:
    """Run ``mjcorridor COMMAND ARGS...`` (argv: default sys.argv[1:])."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(usage())
        return
    if argv[0] == "--version":
        print(__version__)
        return
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        cli.fail(f"unknown command {name!r}: use one of {', '.join(COMMANDS)} "
                 "(see mjcorridor --help)")
    if (why := cli.unknown_gl()) is not None:    # before a module imports mujoco, which
        cli.fail(why)                            # would raise on it with a traceback
    module, function, _ = COMMANDS[name]
    target = getattr(importlib.import_module(module), function)
    if name == "view":
        rest = ["view", *rest]
    if name in OWN_RUNNER:
        target(rest)
    else:
        cli.run(target, rest)
