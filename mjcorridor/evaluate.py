"""Batched evaluation with the paper's protocol (docs/design.md section 8), and of
continuous traffic flow (section 14).

Per-UAV arrival rate = UAVs that arrived / (N x episodes); deterministic policy; by default
test-mode routes. Episodes run as many worlds at once. With
``EnvConfig.traffic.continuous`` every episode is a world carrying a stream for its horizon
and ``evaluate`` returns a FlowResult: per-flight rates, throughput, delays and the inflow
achieved.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from tqdm.auto import tqdm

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
from .config import EnvConfig
from .policies import Policy, env_config_for
from .routes import Route
from .traffic import FlightRecords


@dataclass(frozen=True)
class EvalResult:
    """Outcome rates per UAV (each of N x episodes UAVs counts once) and mean travel time
    (env steps) of the UAVs that arrived (NaN if none did)."""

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

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class FlowResult:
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
    no flight counts).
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

    def as_dict(self) -> dict:
        return asdict(self)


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


def run_episodes(policy: Policy, batch: CorridorBatch,
                 seed: int) -> tuple[np.ndarray, np.ndarray, FlightRecords]:
    """Run one episode in every world of `batch` (continuous flow: its horizon); returns
    final status, flight steps and the records of its flights (empty without traffic).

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
        if "flights" in info:
            flights.append(info["flights"])
    return batch.status.copy(), batch.flight_steps.copy(), FlightRecords.concatenate(flights)


def evaluate(policy: Policy, route: str | int | Route | None = None, num_uavs: int = 5,
             episodes: int = 2000, mode: str = "kinematic", seed: int = 0,
             test: bool | None = None, config: EnvConfig | None = None, num_worlds: int = 250,
             scene=None, progress: bool = False, scenario: str | None = None,
             warmup: int = 0, cooldown: int = 0) -> EvalResult | FlowResult:
    """Evaluate `policy` (a Policy: anything with ``act(obs, deterministic)``) over `episodes`
    episodes: an EvalResult, or with continuous traffic (config.traffic.continuous) a
    FlowResult of `episodes` worlds each run for the horizon, measuring the flights
    scheduled in [warmup, horizon - cooldown) (see FlowResult).

    route: default the paper's cttc; test: default True (test-mode routes).
    config: the env; by default the one a trained policy was trained with
    (see policies.env_config_for), else the defaults.
    scenario: a named scenario (mjcorridor.scenarios) instead of route, config and test;
    a trained policy must fit its observation layout.

    Episodes run in chunks of `num_worlds` worlds; chunk c is seeded from
    SeedSequence(seed) so results do not depend on the machine.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if scenario is not None:
        route, config, test = resolve(route, config, test, scene, scenario)
    config = env_config_for(policy, config)
    if config.traffic.continuous:
        check_window(config.traffic.horizon, warmup, cooldown)
    route = "cttc" if route is None and scene is None else route
    test = True if test is None else test
    chunks = [min(num_worlds, episodes - start) for start in range(0, episodes, num_worlds)]
    seeds = np.random.SeedSequence(seed).generate_state(len(chunks))
    statuses, flights, records = [], [], []
    batches: dict[int, CorridorBatch] = {}
    for size, chunk_seed in tqdm(list(zip(chunks, seeds, strict=True)), disable=not progress,
                                 desc=f"eval N={num_uavs}", unit="chunk"):
        if size not in batches:
            batches[size] = CorridorBatch(size, num_uavs, route, mode, config=config, test=test,
                                          scene=scene)
        status, flight, record = run_episodes(policy, batches[size], int(chunk_seed))
        statuses.append(status)
        flights.append(flight)
        records.append(record)
    label = scenario or (str(scene) if scene is not None else (
        route.spec if isinstance(route, Route) else str(route)))
    traffic = config.traffic
    if traffic.continuous:
        return FlowResult(route=label, num_uavs=num_uavs, worlds=episodes,
                          horizon=traffic.horizon, warmup=warmup, cooldown=cooldown, mode=mode,
                          schedule=traffic.schedule,
                          inflow=float("nan") if traffic.inflow is None else traffic.inflow,
                          **flow_metrics(_offset_worlds(records, chunks), episodes, traffic.horizon,
                                         warmup, cooldown))
    status = np.concatenate(statuses)
    flight = np.concatenate(flights)
    total = status.size
    arrived = status == ARRIVED
    return EvalResult(
        route=label, num_uavs=num_uavs,
        episodes=episodes, mode=mode,
        arrival_rate=float(arrived.sum() / total),
        collision_rate=float((status == COLLIDED).sum() / total),
        breach_rate=float((status == BREACHED).sum() / total),
        timeout_rate=float((status == TIMEOUT).sum() / total),
        mean_travel_time=float(flight[arrived].mean()) if arrived.any() else float("nan"),
        obstacle_rate=float((status == OBSTACLE).sum() / total))
