"""Render one rollout of a policy to an MP4 (H.264) and a PNG still, headless.

    python eval/render_rollout.py --policy scripted --route cttc --uavs 6 --out out/cttc.mp4
    python eval/render_rollout.py --policy assets/policies/transrl-4.pt \\
        --route assets/scenes/cttc.xml --mode physics --camera tracking --size 1280x720
    python eval/render_rollout.py --scenario htransrl-l20 --uavs 9 --out l20.mp4
    python eval/render_rollout.py --physics quadrotor --camera tracking --out quad.mp4
    python eval/render_rollout.py --traffic poisson --rate 0.5 --max-steps 300 --out flow.mp4
    python eval/render_rollout.py --route net-merge --uavs 12 --camera tracking --out merge.mp4
    python eval/render_rollout.py --scenario htransrl-l21 --uavs 20 --safety cbf --out cbf.mp4

The episode is simulated first and recorded (UAVs and obstacles), then rendered from the
recording (mjcorridor.render), so the video shows exactly the simulated trajectories.
Prints where the files are and each UAV's outcome. --scenario (instead of --route) takes
the route, EnvConfig (obstacles included) and test mode of a named scenario. --physics
PRESET (physics mode) picks the PhysicsConfig; with ``quadrotor`` the UAVs are drawn as
quadrotors (arms, rotor discs, red at the front) turned to their simulated attitudes.
--traffic waves or poisson renders a stream instead of one episode: continuous flow
(docs/design.md section 14) on --uavs slots for --max-steps steps; UAVs waiting to depart
are not drawn, and the flights are summed up instead of the UAVs.
--route also takes a corridor network layout (net-merge, net-split, net-diamond): every
corridor is drawn and each UAV is coloured by its destination (--color-by destination, the
default on a network; the destination discs have their destination's colour and the
colours are printed), by its path (--color-by path) or by its status (--color-by status,
the default on a route); ended UAVs are greyed in the first two.
--safety cbf or rta flies the policy through the safety filter (docs/safety.md): each frame
rings in cyan the UAVs whose action the filter changed in the step that led to it, and the
printout counts those UAV-steps.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import imageio.v2 as imageio
import numpy as np
from tqdm import tqdm

import mjcorridor as mjc
from mjcorridor import cli, names, shipped
from mjcorridor.config import MODES, PHYSICS_PRESETS, SCHEDULES
from mjcorridor.evaluate import fitted_config, place
from mjcorridor.networks import LAYOUTS, Network
from mjcorridor.policies import env_config_for
from mjcorridor.render import (
    COLOR_BY,
    FrameRenderer,
    Recording,
    gl_backend,
    legend,
    path_legend,
    recorded_frame,
    replay,
    rollout,
    write_mp4,
)
from mjcorridor.routes import parse_spec
from mjcorridor.scenarios import SCENARIOS, scenario


@dataclass(frozen=True)
class RenderedRollout:
    """What main() wrote: the video, the still, and the recording they were drawn from."""

    video: Path
    still: Path
    frames: int
    recording: Recording


def parse_size(text: str) -> tuple[int, int]:
    """argparse type: WIDTHxHEIGHT, even, at most 1280x720 (what H.264 here takes)."""
    try:
        width, height = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must look like 640x480, got {text!r}") from None
    if width % 2 or height % 2 or not (2 <= width <= 1280 and 2 <= height <= 720):
        raise argparse.ArgumentTypeError(
            f"size must be even and at most 1280x720 (H.264), got {text!r}")
    return width, height


def route_arg(text: str) -> str:
    """argparse type: corridor letters, a corridor count, a network layout name
    (networks.LAYOUTS) or an existing scene FILE.xml."""
    if text in LAYOUTS:
        return text
    if text.endswith(".xml"):
        if not Path(text).is_file():
            raise argparse.ArgumentTypeError(f"scene file {text} {cli.absent(text)}")
    else:
        try:
            parse_spec(int(text) if text.isdigit() else text, np.random.default_rng(0))
        except ValueError as err:
            raise argparse.ArgumentTypeError(f"{err}; or a network layout: "
                                             f"{', '.join(LAYOUTS)}") from None
    return text


def policy_arg(text: str) -> str:
    """argparse type: 'scripted', an existing checkpoint file or a shipped policy's name
    (loaded later): 'scripted' or the file's path."""
    if text == "scripted":
        return text
    try:
        return str(shipped.existing(text))
    except (ValueError, FileNotFoundError) as err:
        raise argparse.ArgumentTypeError(f"{err} (or use 'scripted')") from None


STREAM_SLOTS, STREAM_STEPS = 40, 300
"""Default slots and length of a rendered stream (--traffic waves or poisson)."""
STREAM_OPTIONS = {"rate": "poisson", "wave_size": "waves", "wave_interval": "waves"}
"""The stream options and the --traffic schedule each one belongs to."""
STREAM_DEFAULTS = {"rate": 0.3, "wave_size": 3, "wave_interval": 10}


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """The options; a bad one (unknown route letter, missing file, odd size) is one
    ``error:`` line and exit status 2."""
    p = cli.ArgumentParser(prog="mjcorridor render", description=__doc__)
    p.add_argument("--policy", type=policy_arg, default="scripted",
                   help="'scripted' (the baseline controller), a checkpoint PATH.pt or a "
                        "shipped policy's name (transrl-4)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--route", type=route_arg, default=None,
                       help="corridor letters (default cttc), a corridor count, a corridor "
                            f"network layout ({', '.join(LAYOUTS)}) or a scene FILE.xml")
    where.add_argument("--scenario", choices=sorted(SCENARIOS), default=None,
                       help="a named scenario: its route, config (obstacles) and test mode")
    p.add_argument("--uavs", type=cli.positive_int, default=None,
                   help="number of UAVs (default 5, or the scenario's; slots of a stream: "
                        f"{STREAM_SLOTS})")
    p.add_argument("--traffic", choices=SCHEDULES, default="together",
                   help="together: one episode, all UAVs leave at step 0; waves or poisson: "
                        "a continuous stream for --max-steps steps (default "
                        f"{STREAM_STEPS}), slots departing again as their flights end")
    p.add_argument("--rate", type=cli.positive_float, default=None,
                   help=f"--traffic poisson: mean departures per step (default "
                        f"{STREAM_DEFAULTS['rate']})")
    p.add_argument("--wave-size", type=cli.positive_int, default=None,
                   help=f"--traffic waves: UAVs per wave (default {STREAM_DEFAULTS['wave_size']})")
    p.add_argument("--wave-interval", type=cli.positive_int, default=None,
                   help=f"--traffic waves: steps between waves (default "
                        f"{STREAM_DEFAULTS['wave_interval']})")
    p.add_argument("--mode", choices=MODES, default=None,
                   help="simulator backend (default kinematic, or physics with --physics)")
    p.add_argument("--physics", choices=PHYSICS_PRESETS, default=None,
                   help="PhysicsConfig preset of physics mode (implies --mode physics): "
                        "default (point bodies), ideal, realistic, or quadrotor (Crazyflie "
                        "class quadrotors, drawn with arms and rotors at their attitude); "
                        "default: the policy's own")
    p.add_argument("--camera", choices=names.CAMERAS, default=names.OVERVIEW_CAMERA)
    p.add_argument("--color-by", choices=COLOR_BY, default=None,
                   help="UAV colours: by destination (the default on a network), by path, or "
                        "by status (the default on a route: flying yellow, arrived green, "
                        "collided red, breached orange, timeout grey, obstacle magenta)")
    p.add_argument("--size", type=parse_size, default="640x480",
                   help="WIDTHxHEIGHT, even, at most 1280x720")
    p.add_argument("--fps", type=cli.positive_float, default=10.0,
                   help="frames (env steps) per second")
    p.add_argument("--seed", type=int, default=0, help="seed of the route draw and the spawn")
    p.add_argument("--max-steps", type=cli.positive_int, default=None,
                   help="stop after this many steps (default: the episode limit T_max)")
    p.add_argument("--test", action=argparse.BooleanOptionalAction, default=None,
                   help="test-mode routes (quarter tori, longest lanes), as in evaluation "
                        "(default; a scenario sets its own)")
    p.add_argument("--stochastic", action="store_true",
                   help="sample actions instead of the deterministic Beta mode")
    p.add_argument("--out", type=Path, default=Path("out") / "rollout.mp4",
                   help="MP4 path (default under out/, git-ignored)")
    p.add_argument("--still", type=Path, default=None,
                   help="PNG of the middle frame (default: the MP4 path with .png)")
    cli.add_safety(p)
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    args = p.parse_args(argv)
    if args.physics is not None and args.mode == "kinematic":
        p.error(f"argument --physics: not allowed with --mode kinematic (--physics "
                f"{args.physics} runs physics mode)")
    args.mode = args.mode or ("physics" if args.physics is not None else "kinematic")
    if args.scenario is not None:
        if args.test is not None:
            p.error("argument --test/--no-test: not allowed with argument --scenario (it "
                    "sets its own test mode)")
        args.uavs = args.uavs or scenario(args.scenario).num_uavs
    else:
        args.route = args.route or "cttc"
        args.test = True if args.test is None else args.test
    for name, schedule in STREAM_OPTIONS.items():
        if getattr(args, name) is not None and args.traffic != schedule:
            p.error(f"argument --{name.replace('_', '-')}: only with --traffic {schedule} "
                    f"(got --traffic {args.traffic})")
        setattr(args, name, getattr(args, name) or STREAM_DEFAULTS[name])
    if args.traffic != "together":
        args.max_steps = args.max_steps or STREAM_STEPS
        args.uavs = args.uavs or STREAM_SLOTS
    args.uavs = args.uavs or 5
    try:
        cli.writable_file(args.out, "--out", ".mp4")
        cli.writable_file(args.still or args.out.with_suffix(".png"), "--still", ".png")
    except ValueError as err:
        p.error(str(err))
    return args


def adjusted(config: mjc.EnvConfig, args: argparse.Namespace) -> mjc.EnvConfig:
    """`config` with the --physics preset, the --traffic stream and the --safety filter,
    where given."""
    if args.physics is not None:
        config = dataclasses.replace(config, physics=mjc.PhysicsConfig.preset(args.physics))
    if args.traffic != "together":
        config = dataclasses.replace(config, traffic=mjc.TrafficConfig(
            schedule=args.traffic, size=args.wave_size, interval=args.wave_interval,
            rate=args.rate, continuous=True, horizon=args.max_steps))
    if args.safety != "none":
        config = dataclasses.replace(config, safety=mjc.SafetyConfig(mode=args.safety))
    return config


def make_policy(name: str, config: mjc.EnvConfig | None = None):
    """The scripted baseline (for `config`) or a trained policy loaded from a checkpoint
    file or by a shipped policy's name."""
    if name == "scripted":
        return mjc.ScriptedPolicy(config)
    return mjc.load_policy(shipped.existing(name))


def make_batch(args: argparse.Namespace, config: mjc.EnvConfig) -> mjc.CorridorBatch:
    """A one-world batch on the requested route or scene file with `config` (a scene with
    obstacles sets config.obstacles), or on a scenario (its own config); --physics and
    --traffic replace the config's PhysicsConfig and TrafficConfig, --safety its filter."""
    if (args.scenario is not None and args.physics is None and args.traffic == "together"
            and args.safety == "none"):
        return mjc.CorridorBatch(num_worlds=1, num_uavs=args.uavs, mode=args.mode,
                                 seed=args.seed, scenario=args.scenario)
    if args.scenario is not None:    # the scenario's route, config and test mode, spelled out
        preset = scenario(args.scenario)
        return mjc.CorridorBatch(num_worlds=1, num_uavs=args.uavs, route=preset.route,
                                 mode=args.mode, seed=args.seed, test=preset.test,
                                 config=adjusted(preset.config, args))
    config = adjusted(config, args)
    scene = args.route if args.route.endswith(".xml") else None
    route = int(args.route) if args.route.isdigit() else args.route
    return mjc.CorridorBatch(num_worlds=1, num_uavs=args.uavs, route=None if scene else route,
                             mode=args.mode, seed=args.seed, test=args.test, scene=scene,
                             config=config)


def outcome_table(recording: Recording, dt: float) -> str:
    """One line per UAV: name, final status and travel time (arrived UAVs only); on a
    network also its path and destination (indices into network.paths, .destinations)."""
    network = isinstance(recording.route, Network)
    lines = [f"{'uav':<8}{'status':<10}travel time" + ("  path  destination" if network
                                                       else "")]
    for i, status in enumerate(recording.status[-1]):
        name = mjc.STATUS_NAMES[int(status)]
        travel = f"{recording.flight_steps[i] * dt:g}" if status == mjc.ARRIVED else "-"
        lines.append(f"{names.uav(i):<8}{name:<10}{travel}" + (
            f"{'':<{13 - len(travel)}}{recording.paths[i]:<6}{recording.destinations[i]}"
            if network else ""))
    return "\n".join(lines)


def describe_layout(recording: Recording, args: argparse.Namespace) -> str:
    """How the printout names what was flown: route 'letters', or network 'name' (counts;
    a scenario's network is named by the scenario, printed after)."""
    layout = recording.route
    if not isinstance(layout, Network):
        return f"route '{layout.spec}'"
    counts = ", ".join(f"{n} {word}{'s' if n != 1 else ''}" for n, word in (
        (len(layout.corridors), "corridor"), (len(layout.origins), "origin"),
        (len(layout.destinations), "destination"), (len(layout.paths), "path")))
    return ("network" if args.scenario else f"network '{args.route}'") + f" ({counts})"


def flight_summary(flights) -> str:
    """One line on the flights of a stream: how many departed, how they ended, delays."""
    counts = np.bincount(flights.outcome, minlength=len(mjc.STATUS_NAMES))
    ended = ", ".join(f"{counts[code]} {mjc.STATUS_NAMES[code]}"
                      for code in (mjc.ARRIVED, mjc.COLLIDED, mjc.BREACHED, mjc.OBSTACLE)
                      if counts[code])
    flying = int(np.sum(flights.censored & flights.departed))
    delay = flights.delay[flights.departed]
    return (f"{int(flights.departed.sum())} flights departed: {ended or 'none ended'}, "
            f"{flying} still flying at the end; mean delay "
            f"{delay.mean() if len(delay) else float('nan'):.1f} steps")


def main(argv: Sequence[str] | None = None) -> RenderedRollout:
    """Check the GL backend (GLBackendError, one line, before any simulation), roll out,
    render; returns what was written."""
    args = parse_args(argv)
    gl_backend()
    policy = make_policy(args.policy)
    batch = make_batch(args, env_config_for(policy))
    if args.policy == "scripted":
        policy = make_policy(args.policy, batch.config)
    else:   # a scenario's or scene's obstacles may change the observation layout
        where = (f"scenario {args.scenario}" if args.scenario else
                 f"scene {args.route}" if args.route.endswith(".xml") else place(args.route))
        fitted_config(policy, batch.config, Path(args.policy).stem, where)
    recording = rollout(batch, policy, seed=args.seed, max_steps=args.max_steps,
                        deterministic=not args.stochastic, progress=not args.quiet)
    still_path = args.still or args.out.with_suffix(".png")
    still_index = recording.steps // 2
    width, height = args.size
    with FrameRenderer(recording.route, args.uavs, batch.config, width, height,
                       args.camera, args.color_by) as renderer:
        color_by = renderer.color_by
        frames = tqdm(replay(recording, renderer), total=recording.steps + 1, desc="render",
                      unit="frame", disable=args.quiet)
        count = write_mp4(frames, args.out, args.fps)
        imageio.imwrite(still_path, recorded_frame(recording, renderer, still_index))
    print(f"wrote {args.out} ({count} frames, {width}x{height}, {args.fps:g} fps, "
          f"{args.camera} camera) and {still_path} (step {still_index})")
    obstacles = batch.config.obstacles
    body = f" ({batch.config.physics.body} bodies)" if args.mode == "physics" else ""
    print(f"{describe_layout(recording, args)}, {args.mode} mode{body}, {recording.steps} steps"
          + (f", {obstacles.static} static + {obstacles.mobile} mobile obstacles"
             if obstacles.count else "")
          + (f" (scenario {args.scenario})" if args.scenario else ""))
    if isinstance(recording.route, Network) and color_by != "status":
        print(f"UAVs coloured by {color_by} (ended ones greyed): " + "; ".join(
            legend(recording.route) if color_by == "destination"
            else path_legend(recording.route)))
    if recording.changed is not None:
        print(f"safety filter {args.safety}: {int(recording.changed.sum())} UAV-steps changed "
              f"(ringed in cyan)")
    print(flight_summary(recording.flights) if batch.config.traffic.continuous
          else outcome_table(recording, batch.config.limits.dt))
    return RenderedRollout(args.out, still_path, count, recording)
