"""``mjcorridor evaluate``: one policy on one route, scenario or corridor network, the
paper's protocol (mjcorridor.evaluate: deterministic, test mode, per-UAV rates).

    mjcorridor evaluate --policy transrl-4 --route cttc --uavs 5 --episodes 200
    mjcorridor evaluate --policy runs/transrl-4/checkpoints/best.pt --network net-diamond
    mjcorridor evaluate --policy transrl-obstacles --scenario htransrl-l20 --uavs 12
    mjcorridor evaluate --policy scripted --scenario htransrl-l21 --uavs 12 --safety cbf

--policy is 'scripted' (the baseline controller), a shipped policy's name (transrl-4,
transrl-obstacles, ...: mjcorridor.shipped) or a checkpoint file. The table gives each
per-UAV rate with its count of the N x episodes UAVs and its 95% Wilson interval
(mjcorridor.evaluation.intervals); on a network also the arrival per origin-destination
pair. A second table gives the safety figures: how often and how much the safety filter
(--safety) changed the actions, infeasible UAV-steps, the episodes with a collision,
obstacle hit or breach and the time to the first one, and the smallest separations
(mjcorridor.evaluate's SafetyFigures). A bar shows the episodes done when stderr is a
terminal (--no-progress: none).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import mjcorridor as mjc
from mjcorridor import cli, shipped
from mjcorridor.config import MODES, SCHEDULES
from mjcorridor.evaluation import intervals
from mjcorridor.networks import LAYOUTS
from mjcorridor.policies import env_config_for
from mjcorridor.scenarios import SCENARIOS

OUTCOMES = ("arrival", "collision", "breach", "timeout")


def parser() -> cli.ArgumentParser:
    p = cli.ArgumentParser(prog="mjcorridor evaluate", description=__doc__)
    p.add_argument("--policy", default="scripted",
                   help="'scripted', a shipped policy's name or a checkpoint PATH.pt")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--route", help="route letters (cttc) or a corridor count "
                                       "(random routes); leaving out all three: cttc")
    where.add_argument("--scenario", choices=sorted(SCENARIOS), help="a named scenario")
    where.add_argument("--network", choices=LAYOUTS, help="a corridor network layout")
    p.add_argument("--uavs", type=cli.positive_int, default=5, help="UAVs per episode")
    p.add_argument("--episodes", type=cli.positive_int, default=500, help="test episodes")
    p.add_argument("--mode", choices=MODES, default="kinematic")
    p.add_argument("--traffic", choices=SCHEDULES, default="together",
                   help="departure schedule of each episode's UAVs (TrafficConfig)")
    p.add_argument("--seed", type=int, default=0, help="evaluation seed")
    cli.add_safety(p)
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar (there is none when stderr is not a terminal)")
    return p


def load(name: str) -> mjc.Policy:
    """The policy that --policy names (ValueError/FileNotFoundError: one line)."""
    return mjc.ScriptedPolicy() if name == "scripted" else mjc.load_policy(shipped.existing(name))


def rates_table(result: mjc.EvalResult, obstacles: bool = False) -> str:
    """The outcome rates per UAV, each with its count and 95% Wilson interval, and the mean
    travel time as a Markdown table (obstacle hits: a row where the env has obstacles)."""
    uavs = result.num_uavs * result.episodes
    lines = ["| outcome | per-UAV rate | UAVs | 95% interval |", "|---|---|---|---|"]
    for name in OUTCOMES[:1] + (("obstacle",) if obstacles else ()) + OUTCOMES[1:]:
        rate = getattr(result, f"{name}_rate")
        low, high = intervals.rate_interval(rate, uavs)
        lines.append(f"| {name} | {rate:.3f} | {intervals.count_of(rate, uavs)} of {uavs} | "
                     f"[{low:.3f}, {high:.3f}] |")
    lines.append(f"| mean travel time (steps) | {result.mean_travel_time:.1f} | arrived | |")
    return "\n".join(lines)


def safety_table(result: mjc.EvalResult) -> str:
    """The safety figures (mjcorridor.evaluate.SafetyFigures) as a Markdown table."""
    episodes = result.episodes

    def steps(value: float) -> str:
        return "not reached" if math.isnan(value) else f"{value:.0f}"

    rows = [("safety filter", result.safety, ""),
            ("intervention rate", f"{result.intervention_rate:.4f}",
             f"of {result.uav_steps} flying UAV-steps"),
            ("mean correction", f"{result.mean_correction:.4f}",
             "norm of a_safe - a_nominal, mean over the UAV-steps"),
            ("infeasible UAV-steps", str(result.infeasible_steps), ""),
            ("episodes with a violation", f"{result.violation_episodes} of {episodes}",
             "collision, obstacle hit or breach"),
            ("first violation, median step", steps(result.first_violation_median),
             "Kaplan-Meier, clean episodes censored at their end"),
            ("first violation, median of those with one",
             "-" if math.isnan(result.first_violation_observed)
             else f"{result.first_violation_observed:.0f}", "")]
    rows += [(f"smallest {kind} separation", f"{getattr(result, f'min_{kind}'):.3f}",
              "end of step") for kind in ("pair", "wall", "obstacle")]
    lines = ["| safety | value | note |", "|---|---|---|"]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in rows]
    return "\n".join(lines)


def pairs_table(result: mjc.EvalResult) -> str:
    """A network's arrival per origin-destination pair, with counts and intervals."""
    lines = ["| origin -> destination | arrival | UAVs | 95% interval |", "|---|---|---|---|"]
    for pair in result.pairs:
        if not pair.uavs:
            lines.append(f"| {pair.label} | - | 0 | |")
            continue
        low, high = intervals.wilson(pair.arrived, pair.uavs)
        lines.append(f"| {pair.label} | {pair.arrival_rate:.3f} | {pair.arrived} of "
                     f"{pair.uavs} | [{low:.3f}, {high:.3f}] |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> mjc.EvalResult:
    """Parse, evaluate, print the table; returns the EvalResult."""
    args = parser().parse_args(argv)
    policy = load(args.policy)
    config = None
    if args.traffic != "together":
        config = dataclasses.replace(env_config_for(policy),
                                     traffic=mjc.TrafficConfig(schedule=args.traffic))
    route = args.network or args.route
    if route is not None and route.isdigit():
        route = int(route)
    result = mjc.evaluate(policy, route=route, scenario=args.scenario, num_uavs=args.uavs,
                          episodes=args.episodes, mode=args.mode, seed=args.seed,
                          config=config, progress=False if args.no_progress else None,
                          name=args.policy, safety=args.safety)
    flown = config or (mjc.scenario(args.scenario).config if args.scenario
                       else env_config_for(policy))
    print(f"{args.policy} on {result.route}, {args.uavs} UAVs, {args.episodes} episodes, "
          f"{args.mode} mode, traffic {args.traffic}, safety {args.safety}, seed {args.seed}\n")
    print(rates_table(result, obstacles=flown.obstacles.count > 0))
    print("\n" + safety_table(result))
    if result.pairs:
        print("\n" + pairs_table(result))
    return result
