"""The main job: evaluate the shipped TransRL-4 policy (or the scripted baseline when no
policy is shipped) on the paper's route cttc, print the per-UAV outcome rates, then
render one episode headless to an MP4 and a PNG still (out/demo.mp4, .png) and print each
UAV's outcome; the rates come with their counts and 95% Wilson intervals, beside the
safety figures (with --safety cbf or rta the policy flies through the safety filter,
docs/safety.md, and the video rings the UAVs whose action it changed).

    python -m eval.demo [--uavs 7] [--episodes 500] [--policy auto|scripted|PATH.pt]
        [--safety none|cbf|rta]
"""

from __future__ import annotations

import time
from pathlib import Path

import mjcorridor as mjc
from mjcorridor import cli, shipped
from mjcorridor.evaluation import cli_evaluate, render_rollout
from mjcorridor.render import gl_backend

SHIPPED = "transrl-4"
"""The shipped policy that --policy auto flies (mjcorridor.shipped)."""


def pick_policy(name: str) -> tuple[object, str, str]:
    """(policy, label, source) for 'auto' (shipped TransRL-4 if present), 'scripted', a
    shipped policy's name or a path; source is what render_rollout's --policy takes."""
    if name == "scripted" or (name == "auto" and SHIPPED not in shipped.names()):
        return mjc.ScriptedPolicy(), "scripted baseline", "scripted"
    path = shipped.existing(SHIPPED if name == "auto" else name)
    label = f"shipped {path.stem}" if path.parent == shipped.policy_dir() else str(path)
    return mjc.load_policy(path), label, str(path)


def main(argv: list[str] | None = None) -> mjc.EvalResult:
    parser = cli.ArgumentParser(prog="mjcorridor demo", description=__doc__)
    parser.add_argument("--policy", default="auto",
                        help="auto (shipped TransRL-4, else scripted), scripted, a shipped "
                             "policy's name (transrl-obstacles) or a .pt file")
    parser.add_argument("--route", type=render_rollout.route_arg, default="cttc",
                        help="route letters, a network layout (net-merge, net-split, "
                             "net-diamond) or a scene .xml file")
    parser.add_argument("--uavs", type=cli.positive_int, default=7, help="UAVs per episode")
    parser.add_argument("--episodes", type=cli.positive_int, default=500,
                        help="test-mode episodes")
    parser.add_argument("--mode", choices=mjc.config.MODES, default="kinematic")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--video", type=Path, default=Path("out") / "demo.mp4",
                        help="where the rendered episode goes (a PNG still is written beside)")
    parser.add_argument("--size", type=render_rollout.parse_size, default="640x480",
                        help="video frame size WIDTHxHEIGHT (even, at most 1280x720)")
    parser.add_argument("--no-video", action="store_true", help="skip rendering")
    cli.add_safety(parser)
    args = parser.parse_args(argv)
    if not args.no_video:
        try:
            cli.writable_file(args.video, "--video", ".mp4")
        except ValueError as err:
            parser.error(str(err))
    if not args.no_video:
        gl_backend()       # a GL backend that cannot work: one line, before the episodes
    policy, label, source = pick_policy(args.policy)
    scene = args.route if args.route.endswith(".xml") else None
    start = time.perf_counter()
    result = mjc.evaluate(policy, route=args.route if scene is None else None,
                          scene=scene, num_uavs=args.uavs, episodes=args.episodes,
                          mode=args.mode, seed=args.seed, test=True, safety=args.safety)
    print(f"\n{label} on {result.route}, {args.uavs} UAVs, {args.episodes} test episodes, "
          f"{args.mode} mode, safety {args.safety} ({time.perf_counter() - start:.1f} s)\n")
    print(cli_evaluate.rates_table(result))
    print("\n" + cli_evaluate.safety_table(result))
    if not args.no_video:
        print(f"\nrendering one episode (seed {args.seed}):")
        render_rollout.main(["--policy", source, "--route", args.route, "--uavs",
                             str(args.uavs), "--mode", args.mode, "--seed", str(args.seed),
                             "--size", "x".join(map(str, args.size)), "--safety", args.safety,
                             "--out", str(args.video)])
    return result
