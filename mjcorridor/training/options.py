"""The options of a TransRL training run: one dataclass, one flag per field.

``Args`` is what ``train.transrl.main`` takes; ``parse_args`` builds it from the command
line, with each field's help text (kept next to the field, in its metadata) as the flag's
``--help``. ``train.sweep`` passes the same options through to every run of a sweep.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from dataclasses import dataclass, field, replace

import numpy as np
import torch

from mjcorridor import cli
from mjcorridor.config import (
    BACKENDS,
    MODES,
    PHYSICS_PRESETS,
    SAFETY_MODES,
    SCHEDULES,
    EnvConfig,
    Limits,
    SafetyConfig,
    TrafficConfig,
)
from mjcorridor.rewards import TERMS
from mjcorridor.scenarios import scenario
from mjcorridor.transrl.model import DETERMINISTIC

PARALLEL = ("actor", "data")
"""--parallel's choices (train.parallel, train.actor)."""


def option(default, help: str, choices: tuple[str, ...] | None = None, kind: type | None = None):
    """A field of Args: its default, the help text of its flag, its allowed values and the
    type of its value (kind: only where the default does not say, e.g. None)."""
    return field(default=default, metadata={"help": help, "choices": choices, "kind": kind})


@dataclass(frozen=True)
class Args:
    """Options of a TransRL training run (each field is a command-line flag)."""

    # what to train on
    corridors: int = option(4, "n of TransRL-n: every episode draws a random route of n corridors")
    mode: str = option("kinematic", "simulator backend: kinematic or physics")
    physics: str = option(
        "default",
        "physics mode's PhysicsConfig preset: default (point bodies pushed by forces, 20 x "
        "0.05 RK4), ideal (equals kinematic mode), realistic (actuator lag, drag) or "
        "quadrotor (Crazyflie class quadrotors on four rotors, flown by the flight "
        "controller); only with --mode physics", choices=PHYSICS_PRESETS)
    seed: int = option(0, "seeds the routes, spawns, action sampling and minibatch order")
    device: str = option(
        "cpu",
        "where the network is trained (cpu or cuda); rollouts always run on numpy, and the "
        "actor process runs the network on the CPU")
    sync: bool = option(
        False,
        "collect each rollout in this process between two updates (the trainer before the "
        "actor process, bit for bit); default: two processes, see --parallel")
    parallel: str = option(
        "actor",
        "how the run uses a second core (not with --sync): actor = an actor process "
        "collects the next rollout while this one updates, with weights one update old; "
        "data = two processes, each collecting half of the worlds and taking half of every "
        "gradient step, in lockstep (PPO without lag, as --sync; CPU only)",
        choices=PARALLEL)

    # how long
    total_steps: int | None = option(
        None,
        "training length in env steps (one step of one world = the paper's time step); "
        "not given: 3,000,000 for a new run, the checkpoint's own with --resume", kind=int)
    max_minutes: float = option(
        0.0,
        "also stop after this many minutes of wall-clock time (0 = no limit); the final "
        "checkpoint and Fig. 3 are written either way")
    num_worlds: int = option(64, "worlds simulated at once")
    num_uavs: int = option(5, "UAVs per world, taking off together from the first entry disc")
    uav_mix: str = option(
        "",
        "UAV counts of a mix, comma-separated (e.g. 6,12,24,36): the worlds are split evenly "
        "among them, each world keeps its count (the others' slots are padding that never "
        "flies) and validation flies the largest; empty = --num-uavs in every world")
    scenario: str | None = option(
        None,
        "train on a named scenario (mjcorridor.scenarios, e.g. htransrl-train): its env "
        "config (obstacles, token types, token budget) and routes replace --corridors; "
        "--lookahead still applies")
    mixture: bool = option(
        False,
        "train TransRL-G on the scenario mixture (training/mixture.py: random routes of 1-10 "
        "corridors and random networks of up to 12 with merges and splits, 0-7 static and "
        "mobile obstacles, N = 2-48, together, waves and Poisson flow up to 0.8 departures "
        "per step, density growing with the curriculum) in the unified observation layout; "
        "validation flies a fixed held-out set of the mixture's families; replaces "
        "--corridors, --scenario, --num-uavs, --uav-mix and --traffic")
    mixture_groups: int = option(
        8, "--mixture: families flown at once (the worlds are split evenly among them)")
    mixture_redraw: int = option(
        5, "--mixture: rollouts between two draws of every group's family")
    backend: str = option(
        "numpy",
        "how the batches step: numpy (the reference) or numba (compiled kernels, the same "
        "results; needs numba)", choices=BACKENDS)
    traffic: str = option(
        "together",
        "departures: together (every UAV of an episode takes off at step 0, the paper's "
        "episodes) or waves / poisson: continuous flow, each world a stream of flights "
        "for --horizon steps, a slot whose flight ended departing again under the schedule "
        "(--num-uavs slots per world; returns, GAE, statistics and the curriculum per "
        "flight)", choices=SCHEDULES)
    rate: float = option(0.1, "--traffic poisson: mean departures per step in each world")
    wave_size: int = option(1, "--traffic waves: UAVs per wave")
    wave_interval: int = option(10, "--traffic waves: steps between two waves")
    horizon: int = option(
        500,
        "--traffic waves / poisson: steps a world runs before it is reset, at most T_max "
        "(1000), so that only the horizon cuts a flight inside a world")
    safety: str = option(
        "none",
        "the safety filter in the training loop (docs/safety.md): the worlds fly the "
        "filtered action of each UAV (SafetyConfig(mode) with its defaults), PPO learns "
        "from the policy's own sampled action and its log-probability, and the reward gets "
        "the term \"intervention\" (--safety-penalty); validation flies the policy without "
        "the filter", choices=SAFETY_MODES)
    safety_penalty: float = option(
        1.0,
        "--safety cbf / rta: the reward term intervention = -this x |a_flown - a_policy| / "
        "a_max for each UAV at each step it flew (0 when the filter passed its action; a "
        "full a_max of correction costs this / 0.2 steps of the time penalty)")

    # PPO
    rollout_steps: int = option(64, "env steps per world between two PPO updates")
    epochs: int = option(2, "passes over each rollout's transitions")
    minibatch_size: int = option(1024, "transitions per gradient step")
    lr: float = option(1e-3, "Adam learning rate (one optimiser for the shared actor-critic)")
    anneal_lr: bool = option(
        False,
        "decay the learning rate linearly to zero at total_steps (or at max_minutes, whichever "
        "comes first)")
    gamma: float = option(0.99, "discount factor")
    gae_lambda: float = option(0.95, "GAE lambda")
    clip: float = option(0.2, "PPO ratio clip")
    ent_coef: float = option(1e-3, "weight of the Beta entropy bonus")
    vf_coef: float = option(0.5, "weight of the value loss")
    max_grad_norm: float = option(0.5, "gradient norm clip")
    reward_scale: float = option(
        0.01,
        "rewards are multiplied by this for the value function and advantages")

    # curriculum (paper III)
    zeta_start: float = option(0.1, "first curriculum complexity")
    zeta_step: float = option(0.1, "complexity increment")
    promote_rate: float = option(0.8, "arrival rate over the window that raises the complexity")
    promote_window: int = option(50, "finished episodes (worlds) the arrival rate is measured over")

    # network (paper Fig. 2)
    d_model: int = option(32, "width of the embeddings and the transformer")
    heads: int = option(2, "attention heads")
    layers: int = option(1, "transformer encoder blocks")
    ff: int = option(64, "feed-forward width inside an encoder block")
    hidden: int = option(128, "width of the shared actor-critic trunk")
    deterministic: str = option(
        "mode",
        "the policy's deterministic action (validation, evaluation, the file's): mode (each "
        "Beta's mode, the paper's) or mean (the action of the expected acceleration: where "
        "a Beta is wide, its mode points somewhere arbitrary at full strength)",
        choices=DETERMINISTIC)
    lookahead: bool = option(
        True,
        "observe the next corridor (the paper's proposed fix); off = the paper's observation")

    # output and bookkeeping
    threads: int = option(1, "torch CPU threads of the learner (the actor process uses 1)")
    out: str = option(
        "runs/transrl",
        "output folder: checkpoints/, progress.csv, TensorBoard events, fig3.png; one that "
        "holds an earlier run is refused unless --resume continues it or --overwrite "
        "replaces it")
    overwrite: bool = option(
        False,
        "start afresh in an --out that holds an earlier run: its progress.csv, checkpoints/, "
        "tensorboard/ and fig3.png are deleted first (other files stay); not with --resume")
    validate_every: int = option(
        25,
        "every this many updates, fly the deterministic policy on validate_episodes test-mode "
        "routes of `corridors` random corridors (fixed seed) and keep the best as "
        "checkpoints/best.pt (0 = never); the training policy varies a lot between updates")
    validate_episodes: int = option(100, "episodes per validation")
    checkpoint_every: int = option(
        50,
        "write checkpoints/update_XXXXXX.pt every this many updates (0 = only the last)")
    init_policy: str | None = option(
        None,
        "start from the weights of this policy or run checkpoint (e.g. "
        "assets/policies/transrl-4.pt: fine-tuning); its network shape and observation "
        "settings replace --d-model, --heads, --layers, --ff, --hidden and --lookahead; the "
        "optimiser, curriculum (from --zeta-start) and counters start afresh; not with "
        "--resume")
    resume: str | None = option(
        None,
        "checkpoint to continue from: its hyperparameters, weights, optimiser, curriculum and "
        "counters are kept (only max_minutes, out, checkpoint_every, device, threads, "
        "progress, tensorboard and deterministic are taken from these options, and "
        "total_steps when given: "
        "otherwise the checkpoint's); episodes go on where "
        "they were (kinematic mode; physics: they restart); in the run's own --out, "
        "progress.csv goes on from the checkpoint's update (later rows are dropped)")
    progress: bool = option(True, "show a tqdm progress bar")
    tensorboard: bool = option(True, "write TensorBoard events to out/tensorboard/")


def scheme(args: Args) -> str:
    """How a run collects and updates: "sync", "actor" or "data" (--sync, --parallel)."""
    return "sync" if args.sync else args.parallel


DEFAULT_TOTAL_STEPS = 3_000_000
"""--total-steps of a new run that gives none."""

RESUME_OVERRIDES = ("total_steps", "max_minutes", "out", "checkpoint_every", "device",
                    "threads", "progress", "tensorboard", "resume", "overwrite",
                    "deterministic")
"""The options a resumed run takes from the command line (total_steps only when given); the
rest come from the checkpoint."""

_AT_LEAST_1 = ("corridors", "total_steps", "num_worlds", "num_uavs", "rollout_steps", "epochs",
               "minibatch_size", "threads", "promote_window", "validate_episodes", "d_model",
               "heads", "layers", "ff", "hidden", "wave_size", "wave_interval", "horizon",
               "mixture_groups", "mixture_redraw")


def flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def check_args(args: Args) -> None:
    """Raise ValueError naming the first bad option."""
    if args.mode not in MODES:
        raise ValueError(f"--mode must be one of {', '.join(MODES)}, got {args.mode!r}")
    if args.physics not in PHYSICS_PRESETS:
        raise ValueError(f"--physics must be one of {', '.join(PHYSICS_PRESETS)}, got "
                         f"{args.physics!r}")
    if args.physics != "default" and args.mode != "physics":
        raise ValueError(f"--physics {args.physics} needs --mode physics (got --mode "
                         f"{args.mode})")
    if args.parallel not in PARALLEL:
        raise ValueError(f"--parallel must be one of {', '.join(PARALLEL)}, got "
                         f"{args.parallel!r}")
    if args.sync and args.parallel == "data":
        raise ValueError("--sync and --parallel data exclude each other (--sync is one "
                         "process)")
    if scheme(args) == "data" and args.device.split(":")[0] != "cpu":
        raise ValueError(f"--parallel data runs on the CPU (got --device {args.device}); "
                         "use --parallel actor with a GPU")
    if args.init_policy is not None and args.resume is not None:
        raise ValueError("--init-policy and --resume exclude each other (a resumed run "
                         "keeps its own weights)")
    if args.overwrite and args.resume is not None:
        raise ValueError("--overwrite and --resume exclude each other (a resumed run goes on "
                         "in its --out)")
    for name in _AT_LEAST_1:
        if getattr(args, name) is not None and getattr(args, name) < 1:
            raise ValueError(f"{flag(name)} must be >= 1, got {getattr(args, name)}")
    if scheme(args) == "data" and args.num_worlds < 2:
        raise ValueError(f"--parallel data needs --num-worlds >= 2 (half for each process), "
                         f"got {args.num_worlds}")
    uav_counts(args)  # a bad --uav-mix raises here
    traffic_config(args)  # a bad schedule or rate raises here
    if args.traffic != "together" and args.uav_mix:
        raise ValueError("--uav-mix works with --traffic together only")
    if args.horizon > Limits().t_max:
        raise ValueError(f"--horizon must be <= T_max = {Limits().t_max}, got {args.horizon}")
    if args.scenario is not None:
        scenario(args.scenario)  # an unknown name raises, listing the known ones
    if args.safety not in SAFETY_MODES:
        raise ValueError(f"--safety must be one of {', '.join(SAFETY_MODES)}, got "
                         f"{args.safety!r}")
    if args.backend not in BACKENDS:
        raise ValueError(f"--backend must be one of {', '.join(BACKENDS)}, got "
                         f"{args.backend!r}")
    if args.mixture:
        check_mixture(args)
    if args.d_model % args.heads:
        raise ValueError(f"--d-model ({args.d_model}) must be a multiple of --heads "
                         f"({args.heads})")
    if args.device.split(":")[0] not in ("cpu", "cuda"):
        raise ValueError(f"--device must be cpu or cuda, got {args.device!r}")
    if args.device.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError("--device cuda was asked for but torch sees no CUDA device")
    for name in ("zeta_start", "zeta_step", "promote_rate"):
        if not 0.0 < getattr(args, name) <= 1.0:
            raise ValueError(f"{flag(name)} must be in (0, 1], got {getattr(args, name)}")
    for name in ("lr", "clip", "reward_scale", "max_grad_norm"):
        if not 0 < getattr(args, name) < math.inf:
            raise ValueError(f"{flag(name)} must be a finite number > 0, got "
                             f"{getattr(args, name)}")
    for name in ("gamma", "gae_lambda"):
        if not 0.0 <= getattr(args, name) <= 1.0:
            raise ValueError(f"{flag(name)} must be in [0, 1], got {getattr(args, name)}")
    for name in ("max_minutes", "checkpoint_every", "validate_every", "ent_coef", "vf_coef",
                 "safety_penalty"):
        if not 0 <= getattr(args, name) < math.inf:
            raise ValueError(f"{flag(name)} must be a finite number >= 0, got "
                             f"{getattr(args, name)}")


def check_mixture(args: Args) -> None:
    """--mixture draws its own routes, obstacles, UAV counts and schedules: ValueError naming
    an option that would set one of them, or a split of the worlds it cannot fly."""
    for name, default in (("scenario", None), ("uav_mix", ""), ("traffic", "together"),
                          ("mode", "kinematic")):
        if getattr(args, name) != default:
            raise ValueError(f"--mixture and {flag(name)} exclude each other (the mixture "
                             "draws its own scenarios, in kinematic mode)")
    if scheme(args) == "data":
        raise ValueError("--mixture runs with --sync or --parallel actor, not --parallel data")
    if args.num_worlds < args.mixture_groups:
        raise ValueError(f"--mixture needs --num-worlds >= --mixture-groups "
                         f"({args.mixture_groups}), got {args.num_worlds}")


def traffic_config(args: Args) -> TrafficConfig:
    """The TrafficConfig of --traffic: the paper's episodes, or continuous flow under waves
    or poisson departures; ValueError naming a bad --rate."""
    if args.traffic == "together":
        return TrafficConfig()
    if not 0 < args.rate < math.inf:
        raise ValueError(f"--rate must be > 0 (departures per step), got {args.rate}")
    return TrafficConfig(schedule=args.traffic, size=args.wave_size,
                         interval=args.wave_interval, rate=args.rate, continuous=True,
                         horizon=args.horizon)


def flown_config(args: Args, env_config: EnvConfig) -> EnvConfig:
    """The env config the training worlds fly: `env_config` (the policy's, what a checkpoint
    records) with --safety's filter."""
    return replace(env_config, safety=SafetyConfig(mode=args.safety))


def training_terms(args: Args) -> tuple[str, ...]:
    """The reward terms a run's episodes sum and progress.csv logs: the env's, and with a
    safety filter the trainer's "intervention" (``actor.intervention_penalty``)."""
    return TERMS if args.safety == "none" else (*TERMS, "intervention")


def uav_counts(args: Args) -> list[int]:
    """Each world's UAV count (--uav-mix split evenly over the worlds, in blocks, or
    --num-uavs everywhere); ValueError for a bad --uav-mix."""
    if not args.uav_mix:
        return [args.num_uavs] * args.num_worlds
    try:
        mix = [int(x) for x in args.uav_mix.split(",")]
    except ValueError:
        raise ValueError(f"--uav-mix must be comma-separated integers, got "
                         f"{args.uav_mix!r}") from None
    if min(mix) < 1:
        raise ValueError(f"--uav-mix counts must be >= 1, got {args.uav_mix!r}")
    if len(mix) > args.num_worlds:
        raise ValueError(f"--uav-mix has {len(mix)} counts for {args.num_worlds} worlds "
                         "(--num-worlds): every count needs a world")
    sizes = [len(part) for part in np.array_split(np.arange(args.num_worlds), len(mix))]
    return [n for n, size in zip(mix, sizes, strict=True) for _ in range(size)]


def add_arguments(parser: argparse.ArgumentParser, skip: tuple[str, ...] = ()) -> None:
    """One flag per field of Args (except `skip`), with the field's default and help."""
    for f in dataclasses.fields(Args):
        if f.name in skip:
            continue
        helptext = f.metadata["help"]
        if isinstance(f.default, bool):
            parser.add_argument(flag(f.name), action=argparse.BooleanOptionalAction,
                                default=f.default, help=helptext)
        else:
            kind = f.metadata["kind"] or (str if f.default is None else type(f.default))
            parser.add_argument(flag(f.name), type=kind, default=f.default, help=helptext,
                                choices=f.metadata["choices"])


def parse_args(argv: list[str] | None = None, description: str | None = None) -> Args:
    """Args from the command line (a bad value: one ``error:`` line and exit 2)."""
    parser = cli.ArgumentParser(prog="mjcorridor train", description=description)
    add_arguments(parser)
    return Args(**vars(parser.parse_args(argv)))
