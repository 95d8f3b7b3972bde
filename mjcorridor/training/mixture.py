"""The scenario mixture of ``mjcorridor train --mixture`` (TransRL-G; docs/design.md section 9).

One CorridorBatch holds one route spec, one obstacle count, one UAV count and one traffic
schedule, so the mixture is a ``MixtureBatch``: the run's worlds split into `groups`
CorridorBatches side by side, each of its own family, padded to the mixture's largest UAV
count (slots that never fly, as ``MixedBatch`` does for --uav-mix). Every `redraw_every`
rollouts each group draws a new family from the mixture (``draw_family``) and starts
afresh; the episodes cut there end the rollout as any rollout ends (bootstrapped with the
value of the last observation) and are not counted in the statistics. A family is:

- a random route of 1-10 corridors (training mode), or a random network of 3-12 corridors
  with 1-3 junctions, merges and splits (``networks.RandomNetworks``);
- 0-7 obstacles, static and mobile (HTransRL's kinds, jitter and speeds);
- N = 2-48 UAVs (slots of a stream);
- together (the paper's episodes), waves or Poisson departures as continuous flow, at up to
  0.8 departures per step (about the scripted baseline's capacity on long routes).

Curriculum: the trainer's zeta sets the route difficulty (as for TransRL-n) and the density:
the largest N, obstacle count and departure rate drawn grow linearly with zeta
(``MixtureConfig.caps``). Validation flies a fixed held-out set of families drawn at
zeta = 1 from their own seed (``validation_families``), in test mode.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from mjcorridor.batch import CorridorBatch
from mjcorridor.config import EnvConfig, ObservationConfig, TrafficConfig
from mjcorridor.networks import RandomNetworks
from mjcorridor.scenarios import HTRANSRL_OBSTACLES
from mjcorridor.traffic import FlightRecords

PADDING = -1
"""The status of a slot past its world's UAV count (never flies)."""

VALIDATION_SEED = 7_351_901
"""Seeds the held-out validation families and their episodes (VALIDATION_SEED + cell):
used for nothing else (training draws from the run's --seed, tests from small seeds)."""

FAMILY_KEYS = ("kind", "corridors", "merges", "splits", "static", "mobile", "uavs",
               "schedule", "rate", "size", "interval", "seed")
"""A drawn family's fields (plain ints, floats and strings: what a checkpoint stores)."""


@dataclass(frozen=True)
class MixtureConfig:
    """The stated mixture. Ranges are inclusive; shares are probabilities.

    route_corridors: corridors of a random route. network_corridors, max_junctions: those of
      a random network and its merge + split count (at least 1, at most max_junctions and
      (corridors - 1) // 2). network_share: share of networks among the families.
    obstacles: static + mobile count (split uniformly). static_from: static obstacles are
      drawn only at curriculum level zeta >= this (below it every obstacle is mobile): a
      static one needs a corridor whose exit disc lies ObstacleConfig.clearance + r = 5
      from the spawn, and a route of one torus reaches that only when it turns 60 degrees
      (R >= 5), which its training draw guarantees from zeta = 2/3 on (turns of zeta to
      zeta + 0.1 quarter turns). uavs: N (slots of a stream).
    schedules: shares of together, waves, poisson. rate: departures per step of a stream
      (poisson: its rate; waves: at most its size / interval). wave_size: UAVs per wave.
    horizon: steps of a stream world. groups: families flown at once (the worlds are split
      evenly). redraw_every: rollouts between two draws. validation_cells: held-out
      families of a validation.
    """

    route_corridors: tuple[int, int] = (1, 10)
    network_corridors: tuple[int, int] = (3, 12)
    max_junctions: int = 3
    network_share: float = 0.35
    obstacles: tuple[int, int] = (0, 7)
    static_from: float = 0.7
    uavs: tuple[int, int] = (2, 48)
    schedules: tuple[float, float, float] = (0.4, 0.3, 0.3)
    rate: tuple[float, float] = (0.05, 0.8)
    wave_size: tuple[int, int] = (1, 4)
    horizon: int = 300
    groups: int = 8
    redraw_every: int = 5
    validation_cells: int = 8

    def __post_init__(self) -> None:
        for name in ("route_corridors", "network_corridors", "obstacles", "uavs", "rate",
                     "wave_size"):
            low, high = getattr(self, name)
            if not 0 <= low <= high:
                raise ValueError(f"MixtureConfig.{name} must be a range (low <= high, "
                                 f">= 0), got {getattr(self, name)!r}")
        if self.route_corridors[0] < 1 or self.uavs[0] < 1 or self.rate[0] <= 0:
            raise ValueError("MixtureConfig: routes need >= 1 corridor, streams >= 1 UAV "
                             "and a positive rate")
        if self.network_corridors[0] < 3 or self.max_junctions < 1:
            raise ValueError("MixtureConfig: networks need >= 3 corridors and >= 1 junction")
        if abs(sum(self.schedules) - 1.0) > 1e-9 or min(self.schedules) < 0:
            raise ValueError(f"MixtureConfig.schedules must be 3 shares summing to 1, got "
                             f"{self.schedules!r}")
        for name in ("horizon", "groups", "redraw_every", "validation_cells"):
            if getattr(self, name) < 1:
                raise ValueError(f"MixtureConfig.{name} must be >= 1, got "
                                 f"{getattr(self, name)!r}")

    def caps(self, zeta: float) -> tuple[int, int, float]:
        """(largest N, largest obstacle count, largest rate) drawn at curriculum level zeta:
        from the low end of each range at zeta = 0 to its high end at zeta = 1."""
        grow = float(np.clip(zeta, 0.0, 1.0))
        (n0, n1), (m0, m1), (r0, r1) = self.uavs, self.obstacles, self.rate
        return (n0 + round((n1 - n0) * grow), m0 + round((m1 - m0) * grow),
                r0 + (r1 - r0) * grow)


def mixture_config(args) -> MixtureConfig:
    """The MixtureConfig of a run's options (training.options.Args: --mixture-groups,
    --mixture-redraw; the ranges are MixtureConfig's)."""
    return MixtureConfig(groups=args.mixture_groups, redraw_every=args.mixture_redraw)


def draw_family(mix: MixtureConfig, rng: np.random.Generator, zeta: float) -> dict:
    """One family of the mixture at curriculum level zeta (a dict of FAMILY_KEYS)."""
    n_cap, m_cap, r_cap = mix.caps(zeta)
    family = dict.fromkeys(FAMILY_KEYS, 0)
    if rng.random() < mix.network_share:
        corridors = int(rng.integers(mix.network_corridors[0], mix.network_corridors[1] + 1))
        junctions = int(rng.integers(1, min(mix.max_junctions, (corridors - 1) // 2) + 1))
        merges = int(rng.integers(0, junctions + 1))
        family.update(kind="network", corridors=corridors, merges=merges,
                      splits=junctions - merges)
    else:
        family.update(kind="route", corridors=int(rng.integers(mix.route_corridors[0],
                                                                mix.route_corridors[1] + 1)))
    count = int(rng.integers(mix.obstacles[0], m_cap + 1))
    static = int(rng.integers(0, count + 1)) if zeta >= mix.static_from else 0
    family.update(static=static, mobile=count - static,
                  uavs=int(rng.integers(mix.uavs[0], n_cap + 1)))
    schedule = ("together", "waves", "poisson")[int(rng.choice(3, p=mix.schedules))]
    rate = float(rng.uniform(mix.rate[0], r_cap))
    family.update(schedule=schedule, rate=rate, size=1, interval=1)
    if schedule == "waves":
        size = int(rng.integers(mix.wave_size[0], mix.wave_size[1] + 1))
        family.update(size=size, interval=int(np.ceil(size / rate)))
    family["seed"] = int(rng.integers(2**31 - 1))
    return family


def family_setup(family: dict, base: EnvConfig, horizon: int
                 ) -> tuple[int | RandomNetworks, EnvConfig]:
    """(route spec, EnvConfig) of a family: `base` with its obstacles and traffic."""
    spec = (RandomNetworks(family["corridors"], family["merges"], family["splits"])
            if family["kind"] == "network" else family["corridors"])
    obstacles = replace(HTRANSRL_OBSTACLES, static=family["static"], mobile=family["mobile"])
    traffic = (TrafficConfig() if family["schedule"] == "together" else
               TrafficConfig(schedule=family["schedule"], rate=family["rate"],
                             size=family["size"], interval=family["interval"],
                             continuous=True, horizon=horizon))
    return spec, replace(base, obstacles=obstacles, traffic=traffic)


def mixture_env_config() -> EnvConfig:
    """The base EnvConfig of the mixture: the defaults in the unified observation layout,
    without obstacles and with the paper's episodes (what a TransRL-G checkpoint records:
    how ``env_config_for`` flies it without a config)."""
    return EnvConfig(observation=ObservationConfig.unified())


def validation_families(mix: MixtureConfig) -> list[dict]:
    """The held-out families every validation flies: drawn at zeta = 1 from VALIDATION_SEED."""
    rng = np.random.default_rng(VALIDATION_SEED)
    return [draw_family(mix, rng, 1.0) for _ in range(mix.validation_cells)]


def validate(policy, mix: MixtureConfig, base: EnvConfig, episodes: int,
             backend: str = "numpy") -> float:
    """The mean arrival rate of `policy` (deterministic) over the held-out families, each
    flown in test mode for episodes // validation_cells episodes (streams: worlds of the
    horizon, the rate per measured flight), seeded VALIDATION_SEED + cell, on `backend`."""
    from mjcorridor.evaluate import evaluate

    families = validation_families(mix)
    count = max(1, episodes // len(families))
    rates = []
    for cell, family in enumerate(families):
        spec, config = family_setup(family, replace(base, backend=backend), mix.horizon)
        rates.append(evaluate(policy, route=spec, num_uavs=family["uavs"], episodes=count,
                              seed=VALIDATION_SEED + cell, test=True, config=config,
                              num_worlds=count, progress=False).arrival_rate)
    return float(np.mean(rates))


def pad_merge(parts: list[np.ndarray], width: int, fill=0) -> np.ndarray:
    """Per-group arrays (W_g, N_g, ...) -> (sum W_g, width, ...), padded with fill."""
    out = []
    for x in parts:
        wide = np.full((x.shape[0], width, *x.shape[2:]), fill, x.dtype)
        wide[:, :x.shape[1]] = x
        out.append(wide)
    return np.concatenate(out)


def merge_obs(parts: list[dict[str, np.ndarray]], width: int) -> dict[str, np.ndarray]:
    """Per-group observations -> one batch's of `width` slots (padding rows zero)."""
    return {k: pad_merge([p[k] for p in parts], width) for k in parts[0]}


def step_groups(batches: list[CorridorBatch], actions: np.ndarray, width: int):
    """CorridorBatch.step of groups of worlds side by side, as one batch of `width` slots
    (group g: the next batches[g].num_worlds worlds of `actions`, its first num_uavs slots;
    the other slots are padding: status PADDING, never active, zero rows). "final_*" rows in
    world order, the streams' "flights" with world indices of the whole, and a safety
    filter's "safety" (padding: nothing changed)."""
    results, start, offsets = [], 0, []
    for b in batches:
        results.append(b.step(actions[start:start + b.num_worlds, :b.num_uavs]))
        offsets.append(start)
        start += b.num_worlds
    obs, rewards, term, trunc, infos = zip(*results, strict=True)
    info = {"reward_terms": {k: pad_merge([i["reward_terms"][k] for i in infos], width)
                             for k in infos[0]["reward_terms"]},
            "status": pad_merge([i["status"] for i in infos], width, PADDING),
            "active": pad_merge([i["active"] for i in infos], width, False),
            "done_worlds": np.concatenate([i["done_worlds"] for i in infos])}
    if "safety" in infos[0]:
        info["safety"] = {k: pad_merge([i["safety"][k] for i in infos], width)
                          for k in infos[0]["safety"]}
    done = [i for i in infos if "final_status" in i]
    if done:
        info["final_observation"] = merge_obs([i["final_observation"] for i in done], width)
        info["final_status"] = pad_merge([i["final_status"] for i in done], width, PADDING)
        info["final_flight_steps"] = pad_merge([i["final_flight_steps"] for i in done], width)
    flights = [(i["flights"], o) for i, o in zip(infos, offsets, strict=True) if "flights" in i]
    if flights:
        info["flights"] = FlightRecords(*(
            np.concatenate([getattr(f, name) + o if name == "world" else getattr(f, name)
                            for f, o in flights]) for name in FlightRecords._fields))
    return (merge_obs(obs, width), pad_merge(rewards, width), pad_merge(term, width, False),
            pad_merge(trunc, width, False), info)


class MixtureBatch:
    """num_worlds worlds of the mixture as one auto-resetting batch of num_worlds x
    max(uavs) slots, with CorridorBatch's interface as the Collector uses it (and
    ``redraw``). Group g flies worlds starts[g]:starts[g + 1] as one CorridorBatch of its
    family; ``counts`` is each world's UAV count and ``streams`` whether its flights are a
    continuous stream (their episodes come from info["flights"], world indices of this
    batch) rather than the world's one flight per slot."""

    def __init__(self, mix: MixtureConfig, num_worlds: int, seed: int, base: EnvConfig,
                 difficulty: float):
        if num_worlds < mix.groups:
            raise ValueError(f"--num-worlds {num_worlds} is fewer than the mixture's "
                             f"{mix.groups} groups")
        self.mix, self.base, self.num_worlds = mix, base, num_worlds
        self.num_uavs = mix.uavs[1]
        self.rng = np.random.default_rng(seed)
        self.rollouts = 0                  # rollouts begun since the last draw
        self._difficulty = difficulty
        self.sizes = [len(p) for p in np.array_split(np.arange(num_worlds), mix.groups)]
        self._build([draw_family(mix, self.rng, difficulty) for _ in self.sizes])

    def _build(self, families: list[dict]) -> None:
        self.families, self.batches = families, []
        for family, size in zip(families, self.sizes, strict=True):
            spec, config = family_setup(family, self.base, self.mix.horizon)
            self.batches.append(CorridorBatch(num_worlds=size, num_uavs=family["uavs"],
                                              route=spec, config=config, test=False,
                                              seed=family["seed"], auto_reset=True,
                                              difficulty=self._difficulty))
        self.counts = np.repeat([f["uavs"] for f in families], self.sizes)
        self.streams = np.repeat([f["schedule"] != "together" for f in families], self.sizes)
        self.config = self.base

    def begin_rollout(self) -> bool:
        """Count a rollout; every redraw_every-th one (not the first) each group draws a new
        family at the current difficulty. Whether it did (then call reset)."""
        self.rollouts += 1
        if self.rollouts <= self.mix.redraw_every:
            return False
        self.rollouts = 1
        self._build([draw_family(self.mix, self.rng, self._difficulty) for _ in self.sizes])
        return True

    @property
    def status(self) -> np.ndarray:
        return pad_merge([b.status for b in self.batches], self.num_uavs, PADDING)

    @property
    def difficulty(self) -> float:
        return self._difficulty

    @difficulty.setter
    def difficulty(self, value: float) -> None:
        self._difficulty = value
        for b in self.batches:
            b.difficulty = value

    def reset(self, seed: int | None = None) -> tuple[dict[str, np.ndarray], dict]:
        """Reset every world (seed: group g reseeded with seed + g)."""
        obs = [b.reset(seed=None if seed is None else seed + g)[0]
               for g, b in enumerate(self.batches)]
        return merge_obs(obs, self.num_uavs), {"status": self.status}

    def observation(self) -> dict[str, np.ndarray]:
        return merge_obs([b.observation() for b in self.batches], self.num_uavs)

    def step(self, actions: np.ndarray):
        """CorridorBatch.step over all groups (``step_groups``)."""
        return step_groups(self.batches, actions, self.num_uavs)

    def state_dict(self) -> dict:
        return {"families": [dict(f) for f in self.families], "rollouts": self.rollouts,
                "difficulty": self._difficulty, "rng": self.rng.bit_generator.state,
                "groups": [b.state_dict() for b in self.batches]}

    def load_state_dict(self, state: dict) -> None:
        families = state.get("families")
        if (not isinstance(families, list) or len(families) != len(self.sizes)
                or any(set(f) != set(FAMILY_KEYS) for f in families)):
            raise ValueError(f"saved mixture batch does not have {len(self.sizes)} families "
                             "of the mixture (another --num-worlds or mixture?)")
        self._difficulty = state["difficulty"]
        self._build([{k: f[k] for k in FAMILY_KEYS} for f in families])
        for b, s in zip(self.batches, state["groups"], strict=True):
            b.load_state_dict(s)
        self.rollouts = int(state["rollouts"])
        self.rng.bit_generator.state = state["rng"]
