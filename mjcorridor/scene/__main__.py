"""``python -m mjcorridor.scene``: build, check and regenerate corridor scene files."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import numpy as np

from .. import cli, names
from ..routes import Route, make_route, parse_spec
from .files import read_route, regen, save, stale_meshes
from .mjcf import corridor_fields

EPILOG = """examples:
  python -m mjcorridor.scene build --route cttc --seed 0 --test --out assets/scenes/cttc.xml
  python -m mjcorridor.scene check assets/scenes/cttc.xml
  (edit a corridor_k_<field> number in the XML)
  python -m mjcorridor.scene regen assets/scenes/cttc.xml
"""


def describe(route: Route) -> list[str]:
    """One line per corridor: name, type and stored parameters (torus: also R and arc)."""
    lines = []
    for k, corridor in enumerate(route.corridors):
        kind, fields = corridor_fields(corridor)
        params = " ".join(f"{f}=" + ",".join(f"{x:.6g}" for x in v) for f, v in fields.items())
        extra = (f"  (R={corridor.major:.6g}, arc={np.degrees(corridor.arc):.4g} deg)"
                 if kind == names.TORUS_TYPE else "")
        lines.append(f"{names.corridor(k):<12} {kind:<8} {params}{extra}")
    return lines


def _route_spec(text: str) -> str | int:
    """argparse type: corridor letters or a corridor count (checked)."""
    spec = int(text) if text.isdigit() else text
    try:
        parse_spec(spec, np.random.default_rng(0))
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return spec


def parser() -> argparse.ArgumentParser:
    """The command line; a bad argument is one ``error:`` line and exit status 2."""
    p = cli.ArgumentParser(prog="python -m mjcorridor.scene", description=__doc__,
                           epilog=EPILOG)
    sub = p.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="draw a route and write its scene XML and meshes")
    b.add_argument("--route", type=_route_spec, default="cttc",
                   help="corridor letters ('c' cylinder, 't' torus) or a corridor count")
    b.add_argument("--seed", type=int, default=0, help="seed of the route draw")
    b.add_argument("--uavs", type=cli.positive_int, default=5,
                   help="number of UAV bodies in the scene")
    b.add_argument("--test", action="store_true",
                   help="test-mode route: quarter tori and the longest cylinders")
    b.add_argument("--out", required=True, help="XML path; meshes go to <stem>_meshes/ beside it")
    c = sub.add_parser("check", help="validate a scene file and print its route")
    c.add_argument("file")
    r = sub.add_parser("regen", help="rebuild a scene's meshes, discs and cameras from its "
                                     "(edited) corridor parameters")
    r.add_argument("file")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; returns the exit status (check: 1 when the meshes are stale). A bad
    file raises ValueError (one ``error:`` line and exit status 2 under cli.run)."""
    args = parser().parse_args(argv)
    if args.command == "build":
        route = make_route(args.route, rng=np.random.default_rng(args.seed), test=args.test)
        path = save(route, args.uavs, args.out)
        print(f"wrote {path} ({len(route)} corridors, route '{route.spec}', {args.uavs} UAVs)")
    elif args.command == "regen":
        route = regen(args.file)
        print(f"regenerated {args.file} (route '{route.spec}')")
    else:
        route = read_route(args.file)
        problems = stale_meshes(args.file, route)
        print(f"{args.file}: route '{route.spec}', {len(route)} corridors, "
              + ("meshes STALE" if problems else "meshes up to date"))
        print("\n".join(describe(route)))
        if problems:
            print(problems[0], file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    cli.run(lambda argv: sys.exit(main(argv)))
