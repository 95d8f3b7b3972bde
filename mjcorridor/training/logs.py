"""Logging of the TransRL trainer: a CSV row and TensorBoard scalars per update, and the
paper's Fig. 3 (normalised cumulative reward and arrival rate vs time steps) from the CSV,
and the benchmark line printed at the end of a run."""

from __future__ import annotations

import csv
import math
import os
import time
from pathlib import Path

import numpy as np

from mjcorridor.batch import STATUS_NAMES
from mjcorridor.training.mixture import mixture_config
from mjcorridor.training.options import training_terms

STATS = ("policy_loss", "value_loss", "entropy", "approx_kl", "clip_fraction")
"""What each minibatch of an update gives (the row has their means over the update)."""
LOSSES = STATS + ("lag_kl", "lag_truncated")
"""... and, for a rollout collected one update behind, the approx KL from the weights that
collected it to those the update starts from, and the fraction of its importance weights
truncated (both 0 with --sync)."""
SAFETY_RATES = ("intervention_rate", "infeasible_rate")
"""With a safety filter in the loop: the shares of the rollout's flying UAV-steps whose
action it changed and that it found infeasible."""
TIMING = ("collect_s", "update_s", "wait_s", "validate_s", "env_steps_per_s")
"""Seconds the rollout took to collect (in the actor process: alongside the update), the
update, the learner's wait for the rollout (0 with --sync) and the validation; env steps
per second of the learner's loop (collection or wait, and update)."""


def tensorboard_tag(column: str) -> str:
    """CSV column -> grouped TensorBoard tag: reward/<term>, outcome/<status>, losses/...,
    perf/..., safety/... (the filter's rates), the rest under charts/."""
    for prefix, group in (("reward_", "reward/"), ("rate_", "outcome/")):
        if column.startswith(prefix):
            return group + column[len(prefix):]
    group = ("losses/" if column in LOSSES else "perf/" if column in TIMING
             else "safety/" if column in SAFETY_RATES else "charts/")
    return group + column


class Logger:
    """One CSV row (and TensorBoard scalars) per update; Fig. 3 drawn from the CSV."""

    def __init__(self, out: Path, tensorboard: bool, updates: int = 0, global_step: int = 0):
        """updates, global_step: where the run stands (a resumed run: its checkpoint's). An
        existing progress.csv keeps its rows up to that update and loses the later ones
        (they are flown again), and TensorBoard hides the events past global_step."""
        self.path = out / "progress.csv"
        self.dropped = keep_rows(self.path, updates) if self.path.exists() else 0
        self.writer = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter
            self.writer = SummaryWriter(str(out / "tensorboard"),
                                        purge_step=global_step + 1 if global_step else None)

    def row(self, trainer, episodes: list[dict], stats: dict[str, float],
            times: dict[str, float], safety: np.ndarray) -> dict[str, float]:
        """The CSV row of an update; times are TIMING's seconds and "spent", the loop's;
        safety the rollout's actor.SAFETY_COUNTS (with a filter: the rates of its changed
        and infeasible UAV-steps)."""
        zeta = trainer.curriculum.zeta
        ep = {k: np.array([e[k] for e in episodes]) for k in ("zeta", "return", "arrival")}
        row = {"update": trainer.updates, "global_step": trainer.global_step, "zeta": zeta,
               "episodes": len(episodes), "arrival_rate": _mean(ep["arrival"]),
               "episode_return": _mean(ep["return"]),
               "normalized_return": _mean(ep["zeta"] * ep["return"]),
               "normalized_arrival": _mean(ep["zeta"] * ep["arrival"])}
        counts = sum((e["status"] for e in episodes), np.zeros(len(STATUS_NAMES)))
        for name, c in zip(STATUS_NAMES[1:], counts[1:], strict=True):
            row[f"rate_{name}"] = float(c / max(counts.sum(), 1))
        terms = np.mean([e["terms"] for e in episodes], axis=0) if episodes else None
        for k, name in enumerate(training_terms(trainer.args)):
            row[f"reward_{name}"] = float(terms[k]) if terms is not None else float("nan")
        if trainer.args.safety != "none":
            uav_steps, changed, infeasible = (int(x) for x in safety)
            row["intervention_rate"] = changed / uav_steps if uav_steps else float("nan")
            row["infeasible_rate"] = infeasible / uav_steps if uav_steps else float("nan")
        row.update(stats)
        row.update({k: v for k, v in times.items() if k in TIMING})
        row["env_steps_per_s"] = (trainer.args.rollout_steps * trainer.args.num_worlds
                                  / times["spent"])
        return row

    def write(self, row: dict[str, float]) -> None:
        new = not self.path.exists() or self.path.stat().st_size == 0
        with self.path.open("a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(row))
            if new:
                w.writeheader()
            w.writerow(row)
        if self.writer is not None:
            for k, v in row.items():
                if k not in ("update", "global_step") and np.isfinite(v):
                    self.writer.add_scalar(tensorboard_tag(k), v, row["global_step"])

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()


def keep_rows(path: Path, updates: int) -> int:
    """Drop the rows of progress.csv past `updates` (atomically); how many were dropped.
    ValueError if it is not a trainer's progress.csv."""
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        rows, header = list(reader), reader.fieldnames or []
    if header and "update" not in header:
        raise ValueError(f"{path} is not a progress.csv of this trainer (no update column): "
                         "move it away or choose another --out")
    kept = [r for r in rows if r["update"].isdigit() and int(r["update"]) <= updates
            and None not in r.values()]  # (a row cut short by a crash is dropped too)
    if len(kept) < len(rows):
        tmp = path.with_name(path.name + ".tmp")
        with tmp.open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=header)
            w.writeheader()
            w.writerows(kept)
        os.replace(tmp, path)
    return len(rows) - len(kept)


def _mean(x: np.ndarray) -> float:
    return float(np.mean(x)) if len(x) else float("nan")


def plot_fig3(csv_path: Path, png_path: Path, title: str) -> None:
    """The paper's Fig. 3: zeta x discounted episode return and zeta x arrival rate vs steps."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    with csv_path.open() as f:
        rows = list(csv.DictReader(f))
    steps = np.array([float(r["global_step"]) for r in rows])
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for ax, key, label in ((axes[0], "normalized_return", "normalised cumulative reward"),
                           (axes[1], "normalized_arrival", "normalised arrival rate")):
        y = np.array([float(r[key]) for r in rows])
        ok = np.isfinite(y)
        ax.plot(steps[ok], y[ok], alpha=0.3, color="C0")
        smooth = np.convolve(y[ok], np.ones(10) / 10, mode="valid") if ok.sum() >= 10 else y[ok]
        ax.plot(steps[ok][len(steps[ok]) - len(smooth):], smooth, color="C0", label=title)
        ax.set_xlabel("time steps")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    fig.savefig(png_path, dpi=120)
    plt.close(fig)


def expected_end(elapsed: float, steps_done: int, steps_left: int, time_left: float | None,
                 now: float | None = None) -> str:
    """The line a run prints of when it should end: at this process's rate so far
    (`steps_done` env steps in `elapsed` seconds) for the `steps_left`, or when its time
    budget (`time_left` seconds, None = no limit) runs out, whichever comes first."""
    rate = steps_done / elapsed if elapsed > 0 else 0.0
    by_steps = max(steps_left, 0) / rate if rate > 0 else math.inf
    by_time = math.inf if time_left is None else max(time_left, 0.0)
    seconds = min(by_steps, by_time)
    if seconds == math.inf:
        return "expected end: unknown (no env step timed yet)"
    when = time.localtime((time.time() if now is None else now) + seconds)
    minutes, secs = divmod(round(seconds), 60)
    why = "--max-minutes" if by_time < by_steps else f"{rate:,.0f} env steps/s so far"
    return (f"expected end: {time.strftime('%Y-%m-%d %H:%M', when)} (in {minutes // 60}:"
            f"{minutes % 60:02d}:{secs:02d}; {why})")


def shares(t: dict[str, float], scheme: str) -> dict[str, float]:
    """Fractions of the time split, each in [0, 1]: update and waiting of the learner's
    loop ("spent"); collection of it too, but an actor's (alongside) of the loop's whole
    time ("wall": validation and logging included, the actor collects during them too).
    0 where no time was counted."""
    def share(seconds: float, of: float) -> float:
        return min(max(seconds / of, 0.0), 1.0) if of > 0 else 0.0

    collect_of = t["wall"] if scheme == "actor" else t["spent"]
    return {"collect_fraction": share(t["collect_s"], collect_of),
            "update_fraction": share(t["update_s"], t["spent"]),
            "wait_fraction": share(t["wait_s"], t["spent"])}


def summary(trainer, final: Path, start: tuple[int, int]) -> dict:
    """Print the benchmark line of a run and return its result (start: updates and
    transitions when this process began, so a resumed run measures only its own share).

    The time is the learner's loop without validation and logging: collection (with
    --sync, and this process's half when data-parallel) or waiting for the actor's or the
    partner's rollout, and the updates; the collection share of an actor run is the
    actor's busy time, spent alongside, as a share of the loop's whole time (``shares``).
    A process that ran no update prints that instead of a split."""
    a = trainer.args
    t = trainer.time
    spent = t["spent"]
    steps = (trainer.updates - start[0]) * a.rollout_steps * a.num_worlds
    transitions = trainer.transitions - start[1]
    best = final.parent / "best.pt"
    ran = trainer.updates > start[0] and spent > 0
    result = {"checkpoint": str(final), "zeta": trainer.curriculum.zeta,
              "best_checkpoint": str(best) if best.exists() else None,
              "best_validation": trainer.best if trainer.best >= 0 else float("nan"),
              "updates": trainer.updates, "global_step": trainer.global_step,
              "window_arrival": (float(np.mean(trainer.curriculum.window))
                                 if trainer.curriculum.window else float("nan")),
              "env_steps_per_s": steps / spent if ran else float("nan"),
              "transitions_per_s": transitions / spent if ran else float("nan"),
              **shares(t, trainer.scheme), "validate_s": t["validate_s"]}
    how = {"sync": "synchronous", "actor": "actor process",
           "data": "data-parallel, 2 processes"}[trainer.scheme]
    alongside = {"sync": "", "actor": " (collection in the actor, alongside)",
                 "data": " (waiting: for the partner's rollout)"}[trainer.scheme]
    low, high = mixture_config(a).uavs
    uavs = f"{low}-{high} (mixture)" if a.mixture else a.uav_mix or a.num_uavs
    setting = (f"{a.num_worlds} worlds x {uavs} UAVs, {a.mode}, {a.device}, "
               f"{how}")
    rest = (f"zeta {result['zeta']:.1f}; "
            + (f"best validation arrival {result['best_validation']:.3f}"
               if trainer.best >= 0 else "no validation run"))
    if not ran:
        print(f"benchmark: no update ran in this process (update {trainer.updates}, "
              f"{trainer.global_step} of --total-steps {a.total_steps} env steps; {setting}); "
              + rest)
        return result
    print(f"benchmark: {result['env_steps_per_s']:.0f} env steps/s "
          f"({result['transitions_per_s']:.0f} UAV transitions/s) over {spent:.0f} s "
          f"({setting}); "
          f"collection {100 * result['collect_fraction']:.0f}% / update "
          f"{100 * result['update_fraction']:.0f}% / waiting "
          f"{100 * result['wait_fraction']:.0f}%"
          + alongside
          + f"; validation {t['validate_s']:.0f} s; " + rest)
    return result
