"""Batched evaluation with the paper's protocol (docs/design.md section 8), and of
continuous traffic flow (section 14).

Per-UAV arrival rate = UAVs that arrived / (N x episodes); deterministic policy; by default
test-mode routes. Episodes run as many worlds at once. With
``EnvConfig.traffic.continuous`` every episode is a world carrying a stream for its horizon
and ``evaluate`` returns a FlowResult: per-flight rates, throughput, delays and the inflow
achieved.

On a corridor network (docs/design.md section 13) the EvalResult also holds the rates per
origin-destination pair (``pairs``) and the collisions at each merge and split disc
(``junctions``, within JUNCTION_REACH disc radii of its centre); on a route both are empty.

Both results carry the run's safety figures (SafetyFigures: the safety filter flown,
``safety=`` or config.safety, its intervention rate and mean correction, infeasible
UAV-steps, time to first violation per episode and the minimum separations;
evaluation.safety_metrics defines them).
"""

from __future__ import annotations

import sys
from dataclasses import asdict, dataclass, field, replace

import numpy as np
from tqdm.auto import tqdm

from . import shipped
from .batch import (
    ARRIVED,
    BREACHED,
    COLLIDED,
    FLYING,
    OBSTACLE,
    TIMEOUT,
    WAITING,
    CorridorBatch,
    resolve,
)
from .config import SAFETY_MODES, EnvConfig, SafetyConfig
from .evaluation.safety_metrics import SafetyMetrics, first_violation_summary
from .networks import LAYOUTS, Network
from .policies import Policy, env_config_for
from .routes import Route, check_seed
from .traffic import FlightRecords

JUNCTION_REACH = 3.0
"""A collision is a conflict at a junction (a merge or split disc of a network) when the
colliding UAV, at the end of the step in which it collided, is within JUNCTION_REACH times
the disc's radius of the disc centre: 6.0 at r = 2. On the named layouts (quarter tori of
R = 7.5 at the junctions) the two tubes that leave a split, or reach a merge, overlap until
their centrelines are 2r apart, 5.5 from the disc centre; the end of the collision step is
at most v_max * dt (1.5) past where the pair came closer than d_safe. A UAV within reach of
several junctions counts at the nearest one only."""

OUTCOMES = (("arrived", ARRIVED), ("collided", COLLIDED), ("breached", BREACHED),
            ("obstacle", OBSTACLE), ("timeout", TIMEOUT))
"""The per-UAV outcome counts of a PairResult and the status code each counts."""


@dataclass(frozen=True, kw_only=True)
class SafetyFigures:
    """A run's safety figures (evaluation.safety_metrics), per flying UAV-step unless said.

    safety: the filter's mode (config.safety.mode: none, cbf, rta). uav_steps: flying
    UAV-steps. intervention_rate: the share whose action the filter changed by more than
    1e-6 a_max (0 without a filter); mean_correction: mean |a_safe - a_nominal|
    (acceleration units, 0 where unchanged); infeasible_steps: UAV-steps whose constraints
    could not all be met. violation_episodes: episodes (worlds) with a collision, obstacle
    hit or breach; first_violation_median: the Kaplan-Meier median of the step of the first
    one (the others censored at their last step; NaN: not reached, fewer than half had
    one); first_violation_observed: the median over the episodes that had one (NaN: none).
    min_pair, min_wall, min_obstacle: the smallest separation of the run, sampled at the end
    of each step (inf: none measured); episode_minima: per kind, each episode's minimum
    (arrays for a CDF, evaluation.safety_metrics.plot_cdf; not in as_dict)."""

    safety: str = "none"
    uav_steps: int = 0
    intervention_rate: float = float("nan")
    mean_correction: float = float("nan")
    infeasible_steps: int = 0
    violation_episodes: int = 0
    first_violation_median: float = float("nan")
    first_violation_observed: float = float("nan")
    min_pair: float = float("inf")
    min_wall: float = float("inf")
    min_obstacle: float = float("inf")
    episode_minima: dict[str, np.ndarray] | None = field(default=None, repr=False,
                                                         compare=False)

    def as_dict(self) -> dict:
        """The fields as plain values, without episode_minima."""
        out = asdict(replace(self, episode_minima=None))
        del out["episode_minima"]
        return out


SAFETY_COLUMNS = ("safety", "intervention_rate", "mean_correction", "infeasible_steps",
                  "violation_episodes", "first_violation_median", "first_violation_observed",
                  "min_pair", "min_wall", "min_obstacle")
"""The SafetyFigures fields that result tables and CSVs add beside arrival."""


def safety_figures(metrics: SafetyMetrics, mode: str) -> dict:
    """SafetyFigures' fields from the metrics of a run flown with filter `mode`."""
    r = metrics.result()
    return {"safety": mode, "uav_steps": r["uav_steps"],
            "intervention_rate": r["intervention_rate"],
            "mean_correction": r["mean_correction"], "infeasible_steps": r["infeasible_steps"],
            **first_violation_summary(metrics),
            **{f"min_{k}": r[f"min_{k}"] for k in ("pair", "wall", "obstacle")},
            "episode_minima": {k: r[f"world_min_{k}"] for k in ("pair", "wall", "obstacle")}}


@dataclass(frozen=True)
class PairResult:
    """The UAVs of one origin-destination pair of a network over all episodes.

    origin, destination: indices into ``network.origins`` / ``network.destinations`` (as
    ``batch.origins`` / ``batch.destinations``); origin_disc, destination_disc: their disc
    numbers. uavs: UAVs assigned the pair (N x episodes over all pairs); arrived, collided,
    breached, obstacle, timeout: their outcomes at the episode's end (they sum to uavs);
    the rates are those counts / uavs and mean_travel_time the mean flight steps of the
    arrived ones (NaN where there are none)."""

    origin: int
    destination: int
    origin_disc: int
    destination_disc: int
    uavs: int
    arrived: int
    collided: int
    breached: int
    obstacle: int
    timeout: int
    arrival_rate: float
    collision_rate: float
    breach_rate: float
    obstacle_rate: float
    timeout_rate: float
    mean_travel_time: float

    @property
    def label(self) -> str:
        """``disc_<origin> -> disc_<destination>``."""
        return f"disc_{self.origin_disc} -> disc_{self.destination_disc}"


@dataclass(frozen=True)
class JunctionResult:
    """Collisions at one merge or split disc of a network over all episodes.

    disc: the disc number; kind: "merge", "split" or "merge+split" (a disc that is both);
    center: its centre; reach: the distance counted, JUNCTION_REACH x its radius;
    conflicts: UAVs that collided there (see JUNCTION_REACH; each colliding UAV of a pair
    counts); conflict_rate: conflicts / (N x episodes), per UAV like collision_rate."""

    disc: int
    kind: str
    center: tuple[float, float, float]
    reach: float
    conflicts: int
    conflict_rate: float


@dataclass(frozen=True)
class EvalResult(SafetyFigures):
    """Outcome rates per UAV (each of N x episodes UAVs counts once) and mean travel time
    (env steps) of the UAVs that arrived (NaN if none did).

    On a corridor network: pairs, one PairResult per origin-destination pair that has a
    path (in network.paths order), and junctions, one JunctionResult per merge or split disc
    (by disc number); on a route both are empty tuples. Its safety figures: SafetyFigures."""

    route: str
    num_uavs: int
    episodes: int
    mode: str
    arrival_rate: float
    collision_rate: float
    breach_rate: float
    timeout_rate: float
    mean_travel_time: float
    obstacle_rate: float = 0.0
    pairs: tuple[PairResult, ...] = ()
    junctions: tuple[JunctionResult, ...] = ()

    def conflicts(self, kind: str | None = None) -> int:
        """UAVs that collided at a junction: all of them, or at those whose kind includes
        `kind` ("merge" or "split"; a disc that is both counts for each)."""
        if kind not in (None, "merge", "split"):
            raise ValueError(f"kind must be 'merge', 'split' or None, got {kind!r}")
        return sum(j.conflicts for j in self.junctions if kind is None or kind in j.kind)


def pair_results(network: Network, status: np.ndarray, flight: np.ndarray,
                 origins: np.ndarray, destinations: np.ndarray) -> tuple[PairResult, ...]:
    """One PairResult per origin-destination pair of `network` that has a path, from the
    (E, N) final status, flight steps, origin and destination indices of E episodes."""
    pairs = list(dict.fromkeys((p.origin, p.destination) for p in network.paths))
    width = len(network.destinations)
    code = (origins * width + destinations).ravel()
    size = len(network.origins) * width

    def count(mask: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
        return np.bincount(code[mask.ravel()], None if weights is None
                           else weights.ravel()[mask.ravel()], minlength=size)

    uavs = np.bincount(code, minlength=size)
    counts = {name: count(status == value) for name, value in OUTCOMES}
    travel = count(status == ARRIVED, flight.astype(np.float64))
    nan = float("nan")
    out = []
    for o, d in pairs:
        c = o * width + d
        n = int(uavs[c])

        def rate(name: str, c: int = c, n: int = n) -> float:
            return float(counts[name][c] / n) if n else nan

        out.append(PairResult(
            origin=o, destination=d, origin_disc=network.origins[o],
            destination_disc=network.destinations[d], uavs=n,
            **{name: int(counts[name][c]) for name, _ in OUTCOMES},
            arrival_rate=rate("arrived"), collision_rate=rate("collided"),
            breach_rate=rate("breached"), obstacle_rate=rate("obstacle"),
            timeout_rate=rate("timeout"),
            mean_travel_time=(float(travel[c] / counts["arrived"][c]) if counts["arrived"][c]
                              else nan)))
    return tuple(out)


def junction_results(network: Network, status: np.ndarray,
                     positions: np.ndarray) -> tuple[JunctionResult, ...]:
    """One JunctionResult per merge or split disc of `network`, from the (E, N) final
    status and (E, N, 3) final positions of E episodes (a collided UAV's position is where
    its collision step ended: ended UAVs are not moved)."""
    merges, splits = set(network.merge_discs), set(network.split_discs)
    discs = sorted(merges | splits)
    if not discs:
        return ()
    center = network.disc_center[discs]
    reach = JUNCTION_REACH * network.disc_radius[discs]
    where = positions[status == COLLIDED]                                   # (M, 3)
    gap = np.linalg.norm(where[:, None] - center[None], axis=-1)            # (M, J)
    near = gap <= reach
    nearest = np.argmin(np.where(near, gap, np.inf), axis=1)[near.any(axis=1)]
    conflicts = np.bincount(nearest, minlength=len(discs))
    total = status.size
    return tuple(JunctionResult(
        disc=d, kind="+".join(k for k, s in (("merge", merges), ("split", splits)) if d in s),
        center=tuple(float(x) for x in center[j]), reach=float(reach[j]),
        conflicts=int(conflicts[j]), conflict_rate=float(conflicts[j] / total))
        for j, d in enumerate(discs))


@dataclass(frozen=True)
class FlowResult(SafetyFigures):
    """Outcome of continuous flow (docs/design.md section 14): `worlds` worlds of `num_uavs`
    slots, each run for `horizon` steps under `schedule`.

    The *measured* flights are those scheduled in [warmup, horizon - cooldown): a warm-up
    skips the empty corridor of the first steps, a cool-down leaves the last measured
    flights time to finish. Per measured flight (the rates sum to 1): arrival_rate,
    collision_rate, breach_rate, obstacle_rate, timeout_rate (its flight limit, T_max) and
    unfinished_rate (still flying, or never departed, at the horizon); loss_rate =
    1 - arrival_rate. Counts: flights (every record), measured, departed (measured ones),
    in_flight and queued (measured ones unfinished in the air / still waiting).
    Per world and step: inflow (what the schedule asks for; NaN for together),
    achieved_inflow (departures in the measured window, per step) and throughput
    (arrivals from the warm-up on, per 100 steps). mean_delay, p95_delay: steps measured
    flights waited past their scheduled step before departing; slot_bound: the share of
    measured flights that waited for a free slot (non-zero: more slots, num_uavs, would
    have carried more). mean_travel_time: steps measured arrived flights flew (NaN where
    no flight counts). Its safety figures: SafetyFigures (an episode is a world's horizon).
    """

    route: str
    num_uavs: int
    worlds: int
    horizon: int
    warmup: int
    cooldown: int
    mode: str
    schedule: str
    inflow: float
    flights: int
    measured: int
    departed: int
    in_flight: int
    queued: int
    arrival_rate: float
    collision_rate: float
    breach_rate: float
    obstacle_rate: float
    timeout_rate: float
    unfinished_rate: float
    loss_rate: float
    achieved_inflow: float
    throughput: float
    mean_delay: float
    p95_delay: float
    slot_bound: float
    mean_travel_time: float


def check_window(horizon: int, warmup: int, cooldown: int) -> None:
    """ValueError unless 0 <= warmup, 0 <= cooldown and warmup + cooldown < horizon."""
    if not (warmup >= 0 and cooldown >= 0 and warmup + cooldown < horizon):
        raise ValueError(f"warmup ({warmup}) and cooldown ({cooldown}) must be >= 0 and leave "
                         f"part of the horizon ({horizon}) to measure")


def flow_metrics(flights: FlightRecords, worlds: int, horizon: int, warmup: int = 0,
                 cooldown: int = 0) -> dict[str, float]:
    """FlowResult's counts, rates, flow and delay figures from the records of `worlds`
    worlds that each ran `horizon` steps (measured window: see FlowResult)."""
    check_window(horizon, warmup, cooldown)
    stop = horizon - cooldown
    nan = float("nan")
    measured = (flights.scheduled >= warmup) & (flights.scheduled < stop)
    outcome, censored = flights.outcome[measured], flights.censored[measured]
    departed = flights.departed[measured]
    count = int(measured.sum())

    def share(mask: np.ndarray) -> float:
        return float(mask.sum() / count) if count else nan

    arrived = outcome == ARRIVED
    delay = flights.delay[measured][departed]
    leaving = (flights.departure >= warmup) & (flights.departure < stop)
    landing = (flights.outcome == ARRIVED) & (flights.end >= warmup)
    return {
        "flights": flights.count, "measured": count, "departed": int(departed.sum()),
        "in_flight": int(np.sum(censored & departed)),
        "queued": int(np.sum(censored & ~departed)),
        "arrival_rate": share(arrived), "collision_rate": share(outcome == COLLIDED),
        "breach_rate": share(outcome == BREACHED), "obstacle_rate": share(outcome == OBSTACLE),
        "timeout_rate": share((outcome == TIMEOUT) & ~censored),
        "unfinished_rate": share(censored), "loss_rate": 1.0 - share(arrived),
        "achieved_inflow": float(leaving.sum() / (worlds * (stop - warmup))),
        "throughput": float(100.0 * landing.sum() / (worlds * (horizon - warmup))),
        "mean_delay": float(delay.mean()) if len(delay) else nan,
        "p95_delay": float(np.percentile(delay, 95)) if len(delay) else nan,
        "slot_bound": share(flights.slot_wait[measured] > 0),
        "mean_travel_time": (float(flights.travel[measured][arrived].mean()) if arrived.any()
                             else nan),
    }


def _offset_worlds(chunks: list[FlightRecords], sizes: list[int]) -> FlightRecords:
    """The records of consecutive chunks of `sizes` worlds as one, world indices counted
    over all chunks."""
    starts = np.cumsum([0, *sizes[:-1]])
    return FlightRecords.concatenate([chunk._replace(world=chunk.world + start)
                                      for chunk, start in zip(chunks, starts, strict=True)])


def _flying_actions(policy: Policy, obs: dict[str, np.ndarray], status: np.ndarray
                    ) -> np.ndarray:
    """(B, N, 3) actions, asked of the policy for the flying UAVs only (with traffic most
    slots may be waiting: a network would spend a forward pass on each); others get 0.5."""
    flying = status == FLYING
    actions = np.full((*status.shape, 3), 0.5)
    if flying.any():
        actions[flying] = policy.act({k: v[flying] for k, v in obs.items()}, deterministic=True)
    return actions


def run_episodes(policy: Policy, batch: CorridorBatch, seed: int,
                 metrics: SafetyMetrics | None = None
                 ) -> tuple[np.ndarray, np.ndarray, FlightRecords]:
    """Run one episode in every world of `batch` (continuous flow: its horizon); returns
    final status, flight steps and the records of its flights (empty without traffic).
    metrics: a SafetyMetrics of `batch` to update after every step.

    Actions are not clipped: a policy whose action of a flying UAV is outside [0, 1] or not
    finite (or of the wrong shape) is refused with a ValueError naming the policy and the UAV.
    """
    obs, _ = batch.reset(seed)
    flights = []
    staggered = batch.config.traffic.staggered
    while ((batch.status == FLYING) | (batch.status == WAITING)).any():
        try:
            actions = batch.check_actions(_flying_actions(policy, obs, batch.status)
                                          if staggered else policy.act(obs, deterministic=True))
        except ValueError as err:
            raise ValueError(f"policy {type(policy).__name__}: {err}") from None
        obs, *_, info = batch.step(actions)
        if metrics is not None:
            metrics.update(batch, info)
        if "flights" in info:
            flights.append(info["flights"])
    return batch.status.copy(), batch.flight_steps.copy(), FlightRecords.concatenate(flights)


def place(route: str | int | Route | Network | None) -> str:
    """How a message names a route: ``route cttc``, ``network net-diamond``."""
    if isinstance(route, Network):
        return "a corridor network"
    if isinstance(route, str) and route in LAYOUTS:
        return f"network {route}"
    return f"route {route.spec if isinstance(route, Route) else route or 'cttc'}"


def fitted_config(policy: Policy, config: EnvConfig | None, name: str | None,
                  where: str) -> EnvConfig:
    """env_config_for(policy, config), its layout refusal naming the policy (`name`, else
    its class), `where` it was to fly (a scenario, scene or route) and the shipped
    policies whose layout fits."""
    try:
        return env_config_for(policy, config)
    except ValueError as err:
        fit = shipped.fitting(config) if config is not None else ()
        label = name or type(policy).__name__
        raise ValueError(f"policy {label} does not fit {where}: {err}; shipped policies "
                         f"that fit: {', '.join(fit) or 'none'}") from None


def evaluate(policy: Policy, route: str | int | Route | None = None, num_uavs: int = 5,
             episodes: int = 2000, mode: str = "kinematic", seed: int = 0,
             test: bool | None = None, config: EnvConfig | None = None, num_worlds: int = 250,
             scene=None, progress: bool | None = None, scenario: str | None = None,
             warmup: int = 0, cooldown: int = 0, name: str | None = None,
             safety: str | SafetyConfig | None = None) -> EvalResult | FlowResult:
    """Evaluate `policy` (a Policy: anything with ``act(obs, deterministic)``) over `episodes`
    episodes: an EvalResult, or with continuous traffic (config.traffic.continuous) a
    FlowResult of `episodes` worlds each run for the horizon, measuring the flights
    scheduled in [warmup, horizon - cooldown) (see FlowResult).

    route: default the paper's cttc; also a corridor network (a ``networks.Network`` or a
    layout name such as ``"net-diamond"``), where the result adds per origin-destination
    pair rates and junction conflicts (EvalResult.pairs, .junctions); test: default True
    (test-mode routes).
    config: the env; by default the one a trained policy was trained with
    (see policies.env_config_for), else the defaults.
    scenario: a named scenario (mjcorridor.scenarios) instead of route, config and test;
    a trained policy must fit its observation layout.

    Episodes run in chunks of `num_worlds` worlds; chunk c is seeded from
    SeedSequence(seed) so results do not depend on the machine. progress: a bar of the
    episodes done (tqdm, on stderr); None: shown when stderr is a terminal and the episodes
    take more than one chunk. name: how a refusal names the policy (default its class): a
    trained policy whose observation layout does not fit the env is a ValueError naming
    it, the scenario or route, the field that differs and the shipped policies that fit.
    safety: the safety filter to fly the policy through (docs/safety.md): a mode ("none",
    "cbf", "rta") with SafetyConfig's defaults, or a SafetyConfig; None: config.safety
    (the env's, none by default). The result's safety figures: SafetyFigures.
    """
    if not callable(getattr(policy, "act", None)):
        raise TypeError(f"policy must have act(obs, deterministic) (a Policy, e.g. "
                        f"mjc.ScriptedPolicy() or mjc.load_policy(path)), got {policy!r}")
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if num_worlds < 1:
        raise ValueError(f"num_worlds must be >= 1, got {num_worlds}")
    if warmup < 0 or cooldown < 0:
        raise ValueError(f"warmup ({warmup}) and cooldown ({cooldown}) must be >= 0")
    check_seed(seed, "evaluate")
    if isinstance(safety, str):
        if safety not in SAFETY_MODES:
            raise ValueError(f"safety must be one of {', '.join(SAFETY_MODES)} or a "
                             f"SafetyConfig, got {safety!r}")
        safety = SafetyConfig(mode=safety)
    elif safety is not None and not isinstance(safety, SafetyConfig):
        raise TypeError(f"safety must be a mode name or a SafetyConfig, got "
                        f"{type(safety).__name__}")
    if scenario is not None:
        route, config, test = resolve(route, config, test, scene, scenario)
    config = fitted_config(policy, config, name, f"scenario {scenario}" if scenario else (
        f"scene {scene}" if scene is not None else place(route)))
    if safety is not None:
        config = replace(config, safety=safety)
    if config.traffic.continuous:
        check_window(config.traffic.horizon, warmup, cooldown)
    route = "cttc" if route is None and scene is None else route
    test = True if test is None else test
    chunks = [min(num_worlds, episodes - start) for start in range(0, episodes, num_worlds)]
    seeds = np.random.SeedSequence(seed).generate_state(len(chunks))
    statuses, flights, records, ends, tallies = [], [], [], [], []
    batches: dict[int, CorridorBatch] = {}
    if progress is None:
        progress = sys.stderr.isatty() and len(chunks) > 1
    bar = tqdm(total=episodes, disable=not progress, desc=f"eval N={num_uavs}",
               unit="episode")
    for size, chunk_seed in zip(chunks, seeds, strict=True):
        if size not in batches:
            batches[size] = CorridorBatch(size, num_uavs, route, mode, config=config, test=test,
                                          scene=scene)
        batch = batches[size]
        tallies.append(SafetyMetrics(batch))
        status, flight, record = run_episodes(policy, batch, int(chunk_seed), tallies[-1])
        statuses.append(status)
        flights.append(flight)
        records.append(record)
        if batch.network is not None:     # who flew where, and where the collided ones stopped
            ends.append((batch.origins.copy(), batch.destinations.copy(),
                         batch.positions.copy()))
        bar.update(size)
    bar.close()
    network = batches[chunks[0]].network
    label = scenario or (str(scene) if scene is not None else (
        route.spec if isinstance(route, Route) else "network" if isinstance(route, Network)
        else str(route)))
    traffic = config.traffic
    figures = safety_figures(SafetyMetrics.concatenate(tallies), config.safety.mode)
    if traffic.continuous:
        return FlowResult(route=label, num_uavs=num_uavs, worlds=episodes,
                          horizon=traffic.horizon, warmup=warmup, cooldown=cooldown, mode=mode,
                          schedule=traffic.schedule,
                          inflow=float("nan") if traffic.inflow is None else traffic.inflow,
                          **flow_metrics(_offset_worlds(records, chunks), episodes, traffic.horizon,
                                         warmup, cooldown), **figures)
    status = np.concatenate(statuses)
    flight = np.concatenate(flights)
    total = status.size
    arrived = status == ARRIVED
    pairs: tuple[PairResult, ...] = ()
    junctions: tuple[JunctionResult, ...] = ()
    if network is not None:
        origins, destinations, positions = (np.concatenate(a) for a in zip(*ends, strict=True))
        pairs = pair_results(network, status, flight, origins, destinations)
        junctions = junction_results(network, status, positions)
    return EvalResult(
        route=label, num_uavs=num_uavs,
        episodes=episodes, mode=mode,
        arrival_rate=float(arrived.sum() / total),
        collision_rate=float((status == COLLIDED).sum() / total),
        breach_rate=float((status == BREACHED).sum() / total),
        timeout_rate=float((status == TIMEOUT).sum() / total),
        mean_travel_time=float(flight[arrived].mean()) if arrived.any() else float("nan"),
        obstacle_rate=float((status == OBSTACLE).sum() / total), pairs=pairs,
        junctions=junctions, **figures)
