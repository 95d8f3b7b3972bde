"""Named scenarios: a route spec and an EnvConfig under one name (docs/design.md section 12).

    mjc.scenario("htransrl-l21")          # -> Scenario(route="cttcttcttc", config=..., ...)
    mjc.CorridorBatch(num_worlds=64, num_uavs=36, scenario="htransrl-l21")

The env, the batch, ``evaluate``, the trainer and the CLIs take ``scenario=``; nothing else
knows the names. Each entry says where its values come from.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from .config import EnvConfig, ObservationConfig, ObstacleConfig


@dataclass(frozen=True)
class Scenario:
    """route: letters or a corridor count (random routes). test: the paper's test-mode
    routes (quarter tori, 20-long lanes). num_uavs: the count the source used (a default;
    any N that fits the entry disc works). source: where the values come from."""

    name: str
    route: str | int
    config: EnvConfig
    test: bool
    num_uavs: int
    description: str
    source: str


HTRANSRL_OBSTACLES = ObstacleConfig(static=4, mobile=3, radius=0.0, jitter=0.003,
                                    speed_min=0.5, speed_max=2.0, margin=10.0)
"""4 static points jittering about +-0.005 per axis per step (a std of 0.003) and 3 mobile
points between waypoints of the route's box enlarged by 10, speed U(0.5, 2.0)."""

HTRANSRL_OBSERVATION = ObservationConfig(max_neighbors=10, token_types=True)
"""Sensing radius 6.0 (HTransRL's test value; it trains with 6.75, one policy here keeps one
layout), a token budget of 10 for dense scenes, token type flags (UAV, static, mobile)."""

HTRANSRL = replace(EnvConfig(), observation=HTRANSRL_OBSERVATION, obstacles=HTRANSRL_OBSTACLES)
HTRANSRL_SOURCE = ("HTransRL (Yu, Li, Ansari, Sun, IEEE Trans. Mobile Computing 2025) and its "
                   "public code: obstacle counts, jitter, speeds, box margin, routes and UAV "
                   "counts. Rewards, limits and spawn stay the paper's (TransRL Table I), "
                   "with -80 for an obstacle hit (HTransRL ends the UAV without a penalty).")

SCENARIOS: dict[str, Scenario] = {s.name: s for s in (
    Scenario("paper", "cttc", EnvConfig(), True, 5,
             "the TransRL paper's Fig. 1 / Fig. 6 route, no obstacles",
             "TransRL (Yu et al.): Table I, Fig. 6"),
    Scenario("htransrl-train", 5, HTRANSRL, False, 9,
             "random 5-corridor routes with the curriculum, 4 static + 3 mobile obstacles "
             "(HTransRL trains with 6 to 12 UAVs)", HTRANSRL_SOURCE),
    Scenario("htransrl-l20", "cttcttc", HTRANSRL, True, 12,
             "HTransRL level 20: cttcttc, 4 static + 3 mobile obstacles, test mode "
             "(tested with 6, 9, 12, 18, 24, 36 UAVs)", HTRANSRL_SOURCE),
    Scenario("htransrl-l21", "cttcttcttc", HTRANSRL, True, 12,
             "HTransRL level 21: cttcttcttc, 4 static + 3 mobile obstacles, test mode "
             "(tested with 6, 9, 12, 18, 24, 36 UAVs)", HTRANSRL_SOURCE),
)}


def scenario(name: str) -> Scenario:
    """The scenario called `name`; ValueError listing the known names otherwise."""
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}: use one of {', '.join(SCENARIOS)}")
    return SCENARIOS[name]
