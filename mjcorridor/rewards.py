"""Reward terms of the paper (section III.4) as named (B, N) arrays."""

from __future__ import annotations

import numpy as np

from .config import Rewards
from .events import BoolArray, StepEvents

TERMS = ("arrival", "exit", "breach", "collision", "time", "liability", "obstacle")


def reward_terms(events: StepEvents, flying: BoolArray, cfg: Rewards) -> dict[str, np.ndarray]:
    """Each term for every UAV; UAVs not flying at the start of the step get zeros.

    Liability: for every colliding pair that does not include it, each UAV that flew this
    step gets cfg.liability, unless it arrived this step (winners are not charged).
    """
    charged = flying & ~events.arrived
    others = events.pairs[:, None] - events.partners
    return {
        "arrival": cfg.arrival * events.arrived,
        "exit": cfg.exit * events.exits,
        "breach": cfg.breach * events.breached,
        "collision": cfg.collision * events.collided,
        "time": cfg.time * flying,
        "liability": cfg.liability * others * charged,
        "obstacle": cfg.obstacle * events.obstacle,
    }
