"""Named scenarios: a route spec and an EnvConfig under one name (docs/design.md section 12).

    mjc.scenario("htransrl-l21")          # -> Scenario(route="cttcttcttc", config=..., ...)
    mjc.CorridorBatch(num_worlds=64, num_uavs=36, scenario="htransrl-l21")
    mjc.CorridorBatch(num_worlds=64, num_uavs=36, scenario="net-diamond-obstacles")

The env, the batch, ``evaluate``, the trainer and the CLIs take ``scenario=``; nothing else
knows the names. Each entry says where its values come from.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from .config import EnvConfig, ObservationConfig, ObstacleConfig
from .networks import RandomNetworks


@dataclass(frozen=True)
class Scenario:
    """route: letters, a corridor count (random routes) or a corridor network layout
    (``networks.LAYOUTS``: ``"net-merge"``, ``"net-split"``, ``"net-diamond"``, fixed
    geometry, so test changes nothing there) or ``networks.RandomNetworks`` (a random
    network per world and episode). test: the paper's test-mode routes (quarter
    tori, 20-long lanes). num_uavs: the count the source used (a default;
    any N that fits the entry disc works). source: where the values come from."""

    name: str
    route: str | int | RandomNetworks
    config: EnvConfig
    test: bool
    num_uavs: int
    description: str
    source: str


HTRANSRL_OBSTACLES = ObstacleConfig(static=4, mobile=3, radius=0.0, jitter=0.003,
                                    speed_min=0.5, speed_max=2.0, margin=10.0)
"""4 static points jittering about +-0.005 per axis per step (a std of 0.003) and 3 mobile
points between waypoints of the route's box enlarged by 10, speed U(0.5, 2.0)."""

HTRANSRL_OBSERVATION = ObservationConfig.unified()
"""``ObservationConfig.unified()``, the one layout a policy flies every scenario in (the
scenarios without obstacles take a trained policy's own observation: policies.env_config_for).
Sensing radius 6.0 (HTransRL's test value; it trains with 6.75, one policy here keeps one
layout), a token budget of 10 for dense scenes, of which the 3 nearest obstacles within
the radius always get theirs (HTransRL observes every obstacle within it; with the nearest
first, 36 UAVs fill the budget and an obstacle is seen only within about 2), token type
flags (UAV, static, mobile)."""

HTRANSRL = replace(EnvConfig(), observation=HTRANSRL_OBSERVATION, obstacles=HTRANSRL_OBSTACLES)
HTRANSRL_SOURCE = ("HTransRL (Yu, Li, Ansari, Sun, IEEE Trans. Mobile Computing 2025) and its "
                   "public code: obstacle counts, jitter, speeds, box margin, routes and UAV "
                   "counts. Rewards, limits and spawn stay the paper's (TransRL Table I), "
                   "with -80 for an obstacle hit (HTransRL ends the UAV without a penalty).")

NETWORK_SOURCE = ("this repository's named layouts (mjcorridor/networks.py, docs/design.md "
                  "section 13): r = 2, lanes of 20, quarter tori of R = 7.5; TransRL Table I "
                  "otherwise")

NET_CITY = replace(HTRANSRL, obstacles=replace(HTRANSRL_OBSTACLES, static=12, mobile=6))
"""HTransRL level 21's obstacle densities on net-city: static obstacles per unit of
corridor length (4 on its 151.8; net-city's 448.5 -> 11.8) and mobile ones per unit of the
box they roam (3 in its mean 281,900; net-city's box 577,500 -> 6.1)."""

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
    Scenario("net-merge", "net-merge", EnvConfig(), True, 12,
             "corridor network: two lanes merging onto one trunk (2 origins, 1 destination), "
             "no obstacles", NETWORK_SOURCE),
    Scenario("net-split", "net-split", EnvConfig(), True, 12,
             "corridor network: one trunk splitting into two lanes (1 origin, 2 destinations), "
             "no obstacles", NETWORK_SOURCE),
    Scenario("net-diamond", "net-diamond", EnvConfig(), True, 12,
             "corridor network: a trunk splitting into two branches that merge again "
             "(1 origin, 1 destination, 2 paths), no obstacles", NETWORK_SOURCE),
    Scenario("net-diamond-obstacles", "net-diamond", HTRANSRL, True, 36,
             "net-diamond with HTransRL's obstacles: 4 static (in its corridors) + 3 mobile "
             "(in the box of all of them), typed tokens, a token budget of 10; the networks "
             "policy goal is 36 UAVs", f"{NETWORK_SOURCE}; obstacles: {HTRANSRL_SOURCE}"),
    Scenario("net-city", "net-city", NET_CITY, True, 40,
             "corridor network net-city: 29 corridors on two altitude layers, 4 origins -> 3 "
             "destinations (12 pairs, 21 paths), three merges in sequence, a diamond, three "
             "torus ramps; HTransRL's obstacles scaled to its size (12 static + 6 mobile), "
             "typed tokens, a token budget of 10; never trained on",
             f"{NETWORK_SOURCE}; obstacles: {HTRANSRL_SOURCE}, scaled (NET_CITY)"),
    Scenario("net-train", RandomNetworks(8, merges=1, splits=1), HTRANSRL, False, 12,
             "random corridor networks for training: 8 corridors, one merge and one split "
             "(2 origins, 2 destinations, up to 4 paths), drawn per world and episode with "
             "the curriculum, HTransRL's obstacles and observation",
             f"networks.make_network; obstacles: {HTRANSRL_SOURCE}"),
)}


def scenario(name: str) -> Scenario:
    """The scenario called `name`; ValueError listing the known names otherwise."""
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}: use one of {', '.join(SCENARIOS)}")
    return SCENARIOS[name]
