"""Safety metrics of a run, accumulated step by step (issue 29; docs/design.md section 14):
how often and how much a safety filter changed the policy's actions, and how close the
UAVs came to each other, to their corridor's wall and to the obstacles.

    metrics = SafetyMetrics(batch)            # after batch.reset(...)
    obs, *_, info = batch.step(actions)
    metrics.update(batch, info)               # after every step
    metrics.result()                          # {"intervention_rate": ..., ...}

What is counted, over the *UAV-steps* (a UAV that flew in a step: ``info["active"]``):
- **intervention_rate**: the share whose action the filter changed (``info["safety"]
  ["changed"]``: the acceleration moved by more than ``safety.CHANGED`` = 1e-6 a_max);
  0 without a filter (no ``info["safety"]``).
- **mean_correction**: the mean of ``|a_safe - a_nominal|`` (acceleration units) over them.
- **infeasible_steps**: how many of them the filter could not make meet every constraint,
  and **infeasible_rate** their share.
- **recovering_rate**: the share flown by the RTA form's recovery controller.
- **separations**, at the positions *after* the step of the UAVs that flew in it (so the
  step that ended a flight by a collision, breach or obstacle hit is seen; with traffic a
  slot whose flight ended in the step is not measured: it is already on its next spawn point):
  pair: the distance to the nearest other such UAV of the world within the sensing radius
  (a collision: below d_safe); wall: the distance inside the wall of the UAV's current
  corridor (negative: outside, a breach); obstacle: the distance to the nearest obstacle's
  surface (an obstacle hit: below d_safe). ``min_pair``, ``min_wall``, ``min_obstacle``:
  the smallest over the run (inf: none measured); ``world_min_*`` the smallest per world
  (one episode each: their distribution); ``first_violation``: per world, the first step
  (counted from 1) in which a UAV collided, hit an obstacle or breached (the step's status,
  or with traffic its flight records), or whose pair or obstacle separation fell below
  d_safe or wall below 0 (-1: none). The events are checked along the step's path, the
  separations only at its end, so an episode's minimum can lie above the threshold of the
  event that ended it.
- **time to first violation**, summarised by ``first_violation_summary``: an episode without
  one is censored at its last step (``steps``); the median is the Kaplan-Meier estimate
  (NaN when fewer than half the episodes had a violation by then), beside the median over
  the episodes that had one and their count.

``SafetyMetrics.concatenate`` joins the metrics of several batches (chunks of a run);
``plot_cdf`` draws the per-episode minima's CDFs.

The pair search is all pairs of a world (numpy) or the compiled cell list of
``kernels.nearest_neighbours`` (backend "numba"): the same squared distances, bit for bit.
"""

from __future__ import annotations

import numpy as np

from mjcorridor.names import BREACHED, COLLIDED, OBSTACLE
from mjcorridor.routes import measure

VIOLATIONS = (COLLIDED, BREACHED, OBSTACLE)
"""The status codes of a safety violation (a collision, a breach, an obstacle hit)."""

SEPARATIONS = ("pair", "wall", "obstacle")
"""The separations measured, in the order of the result's min_* and world_min_* keys."""
RESULT_KEYS = ("intervention_rate", "mean_correction", "infeasible_steps", "infeasible_rate",
               "recovering_rate", "uav_steps", "min_pair", "min_wall", "min_obstacle")
"""The scalar results (result()'s keys besides the per-world arrays)."""


def nearest_pair_distance(positions: np.ndarray, flying: np.ndarray, radius: float,
                          backend: str = "numpy") -> np.ndarray:
    """(B, N) distance of each flying UAV to the nearest other flying UAV of its world
    within `radius` (inf: none, or not flying). positions (B, N, 3)."""
    b, n, _ = positions.shape
    scaled = positions * (1.0 / radius)              # the observation's search arithmetic
    if backend == "numba":
        from mjcorridor.kernels import nearest_neighbours
        _, seen, dist2 = nearest_neighbours(np.ascontiguousarray(scaled.reshape(b * n, 3)),
                                            np.ascontiguousarray(flying.reshape(-1)), b, n, 1)
        seen, dist2 = seen.reshape(b, n), dist2.reshape(b, n)
    else:
        gap = [x[:, None, :] - x[:, :, None] for x in np.moveaxis(scaled, -1, 0)]  # j - i
        d2 = gap[0] * gap[0] + gap[1] * gap[1] + gap[2] * gap[2]
        ok = flying[:, :, None] & flying[:, None, :] & ~np.eye(n, dtype=bool) & (d2 < 1.0)
        d2 = np.where(ok, d2, np.inf)
        dist2 = d2.min(axis=-1) if n > 1 else np.full((b, n), np.inf)
        seen = np.isfinite(dist2)
    return np.where(seen & flying, np.sqrt(np.where(seen, dist2, 0.0)) * radius, np.inf)


def separations(batch, active: np.ndarray) -> dict[str, np.ndarray]:
    """(B, N) pair, wall and obstacle separations (see the module) of the `active` UAVs of
    `batch`'s current state; inf where not active (or no obstacle)."""
    cfg = batch.config
    p = np.asarray(batch.positions)
    pair = nearest_pair_distance(p, active, cfg.observation.sensing_radius, batch.backend)
    wall = -measure(batch.packed_routes.local(batch.current_corridor), p).wall
    obstacles = np.asarray(batch.obstacle_positions)
    if obstacles.shape[1]:
        gap = np.linalg.norm(p[:, :, None, :] - obstacles[:, None, :, :], axis=-1)
        obstacle = gap.min(axis=-1) - cfg.obstacles.radius
    else:
        obstacle = np.full(active.shape, np.inf)
    return {"pair": pair, "wall": np.where(active, wall, np.inf),
            "obstacle": np.where(active, obstacle, np.inf)}


class SafetyMetrics:
    """The safety metrics of the module docstring, accumulated over the steps of a batch
    (one episode per world; with continuous flow, a world's horizon)."""

    def __init__(self, batch) -> None:
        self.d_safe = batch.config.limits.d_safe
        b = batch.num_worlds
        self.uav_steps = 0
        self.changed = 0
        self.correction = 0.0
        self.infeasible = 0
        self.recovering = 0
        self.world_min = {name: np.full(b, np.inf) for name in SEPARATIONS}
        self.first_violation = np.full(b, -1, dtype=np.int64)
        self.steps = np.zeros(b, dtype=np.int64)

    def update(self, batch, info: dict) -> None:
        """Count one step: `info` is what batch.step returned, `batch` its state after it."""
        active = np.asarray(info["active"], dtype=bool)
        self.uav_steps += int(active.sum())
        safety = info.get("safety")
        if safety is not None:
            self.changed += int((safety["changed"] & active).sum())
            self.correction += float(np.where(active, safety["correction"], 0.0).sum())
            self.infeasible += int((safety["infeasible"] & active).sum())
            self.recovering += int((safety["recovering"] & active).sum())
        live = active.any(axis=1)
        self.steps += live
        measured = active.copy()
        if "flights" in info:   # a slot whose flight ended sits on its next spawn point
            measured[info["flights"].world, info["flights"].slot] = False
        sep = separations(batch, measured)
        for name in SEPARATIONS:
            self.world_min[name] = np.minimum(self.world_min[name], sep[name].min(axis=1))
        violated = ((sep["pair"] < self.d_safe) | (sep["obstacle"] < self.d_safe)
                    | (sep["wall"] < 0.0)).any(axis=1)
        if "flights" in info:   # continuous flow refills an ended slot inside the step
            rec = info["flights"]
            violated[rec.world[np.isin(rec.outcome, VIOLATIONS) & (rec.departure >= 0)]] = True
        else:
            violated |= (active & np.isin(info["status"], VIOLATIONS)).any(axis=1)
        first = violated & (self.first_violation < 0)
        self.first_violation[first] = self.steps[first]

    def result(self) -> dict:
        """The scalar metrics (RESULT_KEYS; NaN rates when no UAV flew) and, per world,
        world_min_pair / _wall / _obstacle and first_violation (arrays)."""
        steps = self.uav_steps

        def share(count: float) -> float:
            return float(count / steps) if steps else float("nan")

        out = {"intervention_rate": share(self.changed),
               "mean_correction": share(self.correction),
               "infeasible_steps": self.infeasible, "infeasible_rate": share(self.infeasible),
               "recovering_rate": share(self.recovering), "uav_steps": steps}
        for name in SEPARATIONS:
            out[f"min_{name}"] = float(self.world_min[name].min())
            out[f"world_min_{name}"] = self.world_min[name].copy()
        out["first_violation"] = self.first_violation.copy()
        return out

    @classmethod
    def concatenate(cls, parts: list[SafetyMetrics]) -> SafetyMetrics:
        """One SafetyMetrics of the worlds of all `parts` (in order): counts summed,
        per-world arrays joined."""
        if not parts:
            raise ValueError("SafetyMetrics.concatenate needs at least one part")
        out = cls.__new__(cls)
        out.d_safe = parts[0].d_safe
        for name in ("uav_steps", "changed", "correction", "infeasible", "recovering"):
            setattr(out, name, sum(getattr(p, name) for p in parts))
        out.world_min = {name: np.concatenate([p.world_min[name] for p in parts])
                         for name in SEPARATIONS}
        out.first_violation = np.concatenate([p.first_violation for p in parts])
        out.steps = np.concatenate([p.steps for p in parts])
        return out


def kaplan_meier_median(times: np.ndarray, observed: np.ndarray) -> float:
    """The Kaplan-Meier median of event `times` (E,), `observed` (E,) marking the events
    (the others are censored at their time); NaN when the survival never falls to 1/2."""
    survival = 1.0
    for t in np.unique(times[observed]):
        survival *= 1.0 - np.sum(observed & (times == t)) / np.sum(times >= t)
        if survival <= 0.5:
            return float(t)
    return float("nan")


FIRST_VIOLATION_KEYS = ("violation_episodes", "first_violation_median",
                        "first_violation_observed")
"""first_violation_summary's keys."""


def first_violation_summary(metrics: SafetyMetrics) -> dict[str, float | int]:
    """Time to first violation over the episodes (worlds) of `metrics`: how many had one,
    the Kaplan-Meier median step (episodes without one censored at their last step; NaN:
    not reached) and the median step over the episodes that had one (NaN: none did)."""
    seen = metrics.first_violation >= 0
    times = np.where(seen, metrics.first_violation, metrics.steps)
    return {"violation_episodes": int(seen.sum()),
            "first_violation_median": kaplan_meier_median(times, seen),
            "first_violation_observed": (float(np.median(times[seen])) if seen.any()
                                         else float("nan"))}


def plot_cdf(runs: dict[str, dict], path, d_safe: float) -> None:
    """One panel per separation: the empirical CDF of each run's per-episode minima
    (label -> a ``result()``; infinite minima, none measured, left out), with the threshold
    marked (d_safe; the wall at 0); a PNG at `path`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(SEPARATIONS), figsize=(13, 3.8))
    for ax, name in zip(axes, SEPARATIONS, strict=True):
        for label, result in runs.items():
            values = np.sort(result[f"world_min_{name}"])
            values = values[np.isfinite(values)]
            if len(values):
                ax.step(values, np.arange(1, len(values) + 1) / len(values), where="post",
                        label=label)
        ax.axvline(0.0 if name == "wall" else d_safe, color="k", lw=0.8, ls="--")
        ax.set_xlabel(f"episode's minimum {name} separation")
        ax.set_ylabel("share of episodes")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
