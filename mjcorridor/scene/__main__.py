"""``python -m mjcorridor.scene``: build, check, regenerate and view corridor scene files
(of a route, or of a corridor network with merges and splits)."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Sequence

import numpy as np

from .. import cli, names
from ..config import BODIES, EnvConfig, PhysicsConfig
from ..networks import LAYOUTS, Network, RandomNetworks, make_network, network
from ..obstacles import ObstacleState, draw
from ..routes import Route, make_route, parse_spec
from ..scenarios import SCENARIOS, scenario
from .files import (
    read_body,
    read_layout,
    read_obstacles,
    regen,
    save,
    scene_uavs,
    stale_meshes,
)
from .mjcf import corridor_fields
from .network import describe as describe_network
from .obstacles import SceneObstacles, from_state, packed_corridors
from .obstacles import describe as describe_obstacles

EPILOG = """examples:
  python -m mjcorridor.scene build --route cttc --seed 0 --test --out assets/scenes/cttc.xml
  python -m mjcorridor.scene build --route cttc --test --body quadrotor --out cttc-quad.xml
  python -m mjcorridor.scene build --scenario htransrl-l20 --seed 0 \
      --out assets/scenes/htransrl-l20.xml
  python -m mjcorridor.scene build --scenario net-diamond --out assets/scenes/net-diamond.xml
  python -m mjcorridor.scene check assets/scenes/cttc.xml
  (edit a corridor_k_<field> number in the XML)
  python -m mjcorridor.scene regen assets/scenes/cttc.xml
  python -m mjcorridor.scene view assets/scenes/cttc.xml   (needs a display; reloads on edits)
"""


def describe(route: Route | Network) -> list[str]:
    """One line per corridor: name, type and stored parameters (torus: also R and arc; on a
    network also its discs), then a network's graph and paths."""
    lines = []
    for k, corridor in enumerate(route.corridors):
        kind, fields = corridor_fields(corridor)
        params = " ".join(f"{f}=" + ",".join(f"{x:.6g}" for x in v) for f, v in fields.items())
        extra = (f"  (R={corridor.major:.6g}, arc={np.degrees(corridor.arc):.4g} deg)"
                 if kind == names.TORUS_TYPE else "")
        if isinstance(route, Network):
            extra += f"  disc_{route.entry_disc[k]} -> disc_{route.exit_disc[k]}"
        lines.append(f"{names.corridor(k):<12} {kind:<8} {params}{extra}")
    return lines + (describe_network(route) if isinstance(route, Network) else [])


def _what(layout: Route | Network) -> str:
    """"route 'cttc', 4 corridors" or "network, 12 corridors, 1 origin -> 1 destination,
    2 paths"."""
    if isinstance(layout, Route):
        return f"route '{layout.spec}', {len(layout)} corridors"
    return (f"network, {len(layout.corridors)} corridors, {len(layout.origins)} origin(s) -> "
            f"{len(layout.destinations)} destination(s), {len(layout.paths)} paths")


def _uavs(count: int, body: str) -> str:
    """'5 UAVs' (spheres) or '5 quadrotor UAVs'."""
    return f"{count} {'quadrotor ' if body == 'quadrotor' else ''}UAVs"


def _count(obstacles: SceneObstacles) -> str:
    return f"{obstacles.config.static} static + {obstacles.config.mobile} mobile obstacles"


def _route_spec(text: str) -> str | int:
    """argparse type: corridor letters, a corridor count or a network layout (checked)."""
    if text in LAYOUTS:
        return text
    spec = int(text) if text.isdigit() else text
    try:
        parse_spec(spec, np.random.default_rng(0))
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return spec


DEFAULT_UAVS = 5
"""UAV bodies in a scene built from a route or a bare network layout."""


def scenario_scene(name: str, seed: int
                   ) -> tuple[Route | Network, SceneObstacles | None, int, EnvConfig]:
    """A scenario's route or network (a layout, or one drawn with `seed` in its test mode
    and the full curriculum difficulty), its static obstacles drawn on it by obstacles.draw
    (then fixed in the scene), its UAV count and config. A network layout's name
    (networks.LAYOUTS) that is no scenario is the layout with EnvConfig() and
    DEFAULT_UAVS."""
    if name not in SCENARIOS:
        return network(name), None, DEFAULT_UAVS, EnvConfig()
    preset = scenario(name)
    rng = np.random.default_rng(seed)
    draw_args = {"rng": rng, "test": preset.test, "sampling": preset.config.corridors}
    spec = preset.route
    if isinstance(spec, RandomNetworks):
        layout = make_network(spec.corridors, spec.merges, spec.splits, **draw_args)
    elif isinstance(spec, str) and spec in LAYOUTS:
        layout = network(spec)
    else:
        layout = make_route(spec, **draw_args)
    config = preset.config.obstacles
    if not config.count:
        return layout, None, preset.num_uavs, preset.config
    state = ObstacleState.empty(1, config)
    draw(state, np.array([0]), packed_corridors(layout), rng)
    return layout, from_state(config, state), preset.num_uavs, preset.config


def parser() -> argparse.ArgumentParser:
    """The command line; a bad argument is one ``error:`` line and exit status 2."""
    p = cli.ArgumentParser(prog="python -m mjcorridor.scene", description=__doc__,
                           epilog=EPILOG)
    sub = p.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="draw a route (or take a network) and write its scene "
                                     "XML and meshes")
    what = b.add_mutually_exclusive_group()
    what.add_argument("--route", type=_route_spec, default=None,
                      help="corridor letters ('c' cylinder, 't' torus), a corridor count, or "
                           f"a corridor network layout ({', '.join(LAYOUTS)}: its corridors "
                           "and graph) (default cttc)")
    what.add_argument("--scenario", choices=sorted({*SCENARIOS, *LAYOUTS}), default=None,
                      help="a named scenario: its route or network, test mode and obstacles "
                           "(static ones drawn once and fixed in the scene, mobile ones "
                           "drawn per episode); a network layout's name is that layout")
    b.add_argument("--seed", type=int, default=0,
                   help="seed of the route draw (and of the scenario's static obstacles)")
    b.add_argument("--uavs", type=cli.positive_int, default=None,
                   help="number of UAV bodies in the scene (default 5, or the scenario's)")
    b.add_argument("--body", choices=BODIES, default="point",
                   help="how the UAVs are drawn: point (spheres of radius d_safe/2) or "
                        "quadrotor (core, four arms and rotor discs, red at the front, "
                        "spanning d_safe); kept by regen")
    b.add_argument("--test", action="store_true",
                   help="test-mode route: quarter tori and the longest cylinders "
                        "(a scenario sets its own)")
    b.add_argument("--out", default=None,
                   help="XML path; meshes go to <stem>_meshes/ beside it (default "
                        "out/scenes/<route or scenario>.xml: the shipped scenes under "
                        "assets/scenes/ are rewritten only when named)")
    c = sub.add_parser("check", help="validate a scene file and print its route or network")
    c.add_argument("file")
    r = sub.add_parser("regen", help="rebuild a scene's meshes, discs and cameras from its "
                                     "(edited) corridor parameters (keeping its network graph "
                                     "and obstacles)")
    r.add_argument("file")
    v = sub.add_parser("view", help="show a scene in MuJoCo's viewer and reload it whenever "
                                    "the file changes (needs a display)")
    v.add_argument("file")
    v.add_argument("--poll", type=cli.positive_float, default=0.25,
                   help="seconds between looks at the file")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; returns the exit status (check: 1 when the meshes are stale or
    damaged; view: 0 once its window is closed). A bad file raises ValueError (one
    ``error:`` line and exit status 2 under cli.run); view without a display is one
    ``error:`` line too."""
    p = parser()
    args = p.parse_args(argv)
    if args.command == "build":
        obstacles, uavs, config = None, DEFAULT_UAVS, EnvConfig()
        if args.scenario is not None:
            if args.test:
                p.error("--test: a scenario sets its own test mode")
            route, obstacles, uavs, config = scenario_scene(args.scenario, args.seed)
        elif args.route in LAYOUTS:
            if args.test:
                p.error("--test: a network layout is fixed (it has no test mode)")
            route = network(args.route)
        else:
            route = make_route(args.route or "cttc", rng=np.random.default_rng(args.seed),
                               test=args.test)
        uavs = args.uavs or uavs
        config = dataclasses.replace(config, physics=PhysicsConfig(body=args.body))
        out = args.out or f"out/scenes/{args.scenario or args.route or 'cttc'}.xml"
        path = save(route, uavs, out, config, obstacles=obstacles)
        what = (f"{len(route)} corridors, route '{route.spec}'" if isinstance(route, Route)
                else _what(route))
        print(f"wrote {path} ({what}, {_uavs(uavs, args.body)}"
              + (f", {_count(obstacles)})" if obstacles is not None else ")"))
    elif args.command == "view":
        from ..render import NoDisplayError
        from .view import view
        try:
            view(args.file, poll=args.poll)
        except NoDisplayError as err:
            cli.fail(str(err))
    elif args.command == "regen":
        route = regen(args.file)
        obstacles = read_obstacles(args.file, route)
        what = f"route '{route.spec}'" if isinstance(route, Route) else _what(route)
        print(f"regenerated {args.file} ({what}, {read_body(args.file)} UAVs"
              + (f", {_count(obstacles)})" if obstacles is not None else ")"))
    else:
        route = read_layout(args.file)
        obstacles = read_obstacles(args.file, route)
        body = read_body(args.file)
        problems = stale_meshes(args.file, route)
        print(f"{args.file}: {_what(route)}, "
              f"{_uavs(scene_uavs(args.file), body)}, "
              + (f"{_count(obstacles)}, " if obstacles is not None else "")
              + ("meshes STALE or DAMAGED" if problems else "meshes up to date"))
        print("\n".join(describe(route)))
        if obstacles is not None:
            print("\n".join(describe_obstacles(obstacles)))
        if problems:
            print(problems[0], file=sys.stderr)
            return 1
    return 0


def run(argv: Sequence[str] | None = None) -> None:
    """The command line: main under cli.run, exiting with main's status."""
    cli.run(lambda args: sys.exit(main(args)), argv)


if __name__ == "__main__":
    run()
