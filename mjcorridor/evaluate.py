"""Batched evaluation with the paper's protocol (docs/design.md section 8).

Per-UAV arrival rate = UAVs that arrived / (N x episodes); deterministic policy; by default
test-mode routes. Episodes run as many worlds at once.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from tqdm.auto import tqdm

from .batch import ARRIVED, BREACHED, COLLIDED, FLYING, OBSTACLE, TIMEOUT, CorridorBatch, resolve
from .config import EnvConfig
from .policies import Policy, env_config_for
from .routes import Route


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


def run_episodes(policy: Policy, batch: CorridorBatch,
                 seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Run one episode in every world of `batch`; returns final status and flight steps.

    Actions are not clipped: a policy whose action of a flying UAV is outside [0, 1] or not
    finite (or of the wrong shape) is refused with a ValueError naming the policy and the UAV.
    """
    obs, _ = batch.reset(seed)
    while (batch.status == FLYING).any():
        try:
            actions = batch.check_actions(policy.act(obs, deterministic=True))
        except ValueError as err:
            raise ValueError(f"policy {type(policy).__name__}: {err}") from None
        obs, *_ = batch.step(actions)
    return batch.status.copy(), batch.flight_steps.copy()


def evaluate(policy: Policy, route: str | int | Route | None = None, num_uavs: int = 5,
             episodes: int = 2000, mode: str = "kinematic", seed: int = 0,
             test: bool | None = None, config: EnvConfig | None = None, num_worlds: int = 250,
             scene=None, progress: bool = False, scenario: str | None = None) -> EvalResult:
    """Evaluate `policy` (a Policy: anything with ``act(obs, deterministic)``) over `episodes`
    episodes.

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
    route = "cttc" if route is None and scene is None else route
    test = True if test is None else test
    chunks = [min(num_worlds, episodes - start) for start in range(0, episodes, num_worlds)]
    seeds = np.random.SeedSequence(seed).generate_state(len(chunks))
    statuses, flights = [], []
    batches: dict[int, CorridorBatch] = {}
    for size, chunk_seed in tqdm(list(zip(chunks, seeds, strict=True)), disable=not progress,
                                 desc=f"eval N={num_uavs}", unit="chunk"):
        if size not in batches:
            batches[size] = CorridorBatch(size, num_uavs, route, mode, config=config, test=test,
                                          scene=scene)
        status, flight = run_episodes(policy, batches[size], int(chunk_seed))
        statuses.append(status)
        flights.append(flight)
    status = np.concatenate(statuses)
    flight = np.concatenate(flights)
    total = status.size
    arrived = status == ARRIVED
    label = scenario or (str(scene) if scene is not None else (
        route.spec if isinstance(route, Route) else str(route)))
    return EvalResult(
        route=label, num_uavs=num_uavs,
        episodes=episodes, mode=mode,
        arrival_rate=float(arrived.sum() / total),
        collision_rate=float((status == COLLIDED).sum() / total),
        breach_rate=float((status == BREACHED).sum() / total),
        timeout_rate=float((status == TIMEOUT).sum() / total),
        mean_travel_time=float(flight[arrived].mean()) if arrived.any() else float("nan"),
        obstacle_rate=float((status == OBSTACLE).sum() / total))
