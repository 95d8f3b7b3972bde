"""The algorithmic pieces of the TransRL trainer: the paper's curriculum, GAE over per-UAV
trajectories (UAVs of a world end at different steps; worlds auto-reset) and the importance
weights of rollouts collected one update behind."""

from __future__ import annotations

from collections import deque

import numpy as np
import torch

from mjcorridor.transrl.model import evaluate_actions


class Curriculum:
    """zeta = level / 10 rises one step when >= promote_rate of the UAVs arrived over the last
    promote_window finished episodes drawn at the current level (window cleared on a rise)."""

    def __init__(self, start: float = 0.1, step: float = 0.1, rate: float = 0.8,
                 window: int = 50):
        self.zeta, self.step, self.top, self.rate = start, step, 1.0, rate
        self.window: deque[float] = deque(maxlen=window)

    def record(self, arrival_fractions: np.ndarray) -> bool:
        """Add finished episodes (fraction of their UAVs that arrived), oldest first; True if
        zeta rose (the episodes after the one that raised it are dropped: easier routes)."""
        for x in arrival_fractions:
            self.window.append(float(x))
            full = len(self.window) == self.window.maxlen
            if full and np.mean(self.window) >= self.rate and self.zeta < self.top - 1e-9:
                self.zeta = round(min(self.zeta + self.step, self.top), 6)
                self.window.clear()
                return True
        return False

    def state(self) -> dict:
        return {"zeta": self.zeta, "window": list(self.window)}

    def load(self, state: dict) -> None:
        self.zeta = state["zeta"]
        self.window.clear()
        self.window.extend(state["window"])


def compute_gae(rewards: np.ndarray, values: np.ndarray, active: np.ndarray,
                terminated: np.ndarray, truncated: np.ndarray, final_values: np.ndarray,
                next_values: np.ndarray, gamma: float, lam: float):
    """GAE over (T, W, N) per-UAV trajectories; returns (advantages, returns), zero where
    the UAV did not fly.

    A UAV's transitions are the steps it was active; a termination bootstraps with 0, a
    truncation with final_values (V of the final observation), the last rollout step with
    next_values (W, N) (V of the observation after the rollout).
    """
    adv = np.zeros_like(rewards)
    last = np.zeros_like(next_values)
    following = next_values
    for t in reversed(range(len(rewards))):
        bootstrap = np.where(truncated[t], final_values[t], np.where(terminated[t], 0.0,
                                                                     following))
        carry = ~(terminated[t] | truncated[t])
        delta = rewards[t] + gamma * bootstrap - values[t]
        last = np.where(active[t], delta + gamma * lam * carry * last, 0.0)
        adv[t] = last
        following = values[t]
    return adv, np.where(active, adv + values, 0.0)


def clipped_terms(net, own, tokens, mask, actions, old_logp, adv, clip: float,
                  groups: list[int] | None = None):
    """Per transition of a minibatch: PPO's clipped surrogate max(-A r, -A clip(r)) for the
    (normalised) advantages A, and the value, entropy, ratio r and log-ratio it came from;
    each caller takes its own means (groups: see ``TransRLNet.encode``)."""
    logp, entropy, value = evaluate_actions(net, own, tokens, mask, actions, groups)
    log_ratio = logp - old_logp
    ratio = log_ratio.clamp(max=20.0).exp()  # a far-tail old action must not overflow
    surrogate = torch.max(-adv * ratio, -adv * ratio.clamp(1 - clip, 1 + clip))
    return surrogate, value, entropy, ratio, log_ratio


BEHAVIOUR_CLIP = 2.0
"""Importance weights pi_proximal / pi_behaviour are truncated at this (V-trace's rho-bar)."""


def behaviour_weights(proximal_logp: np.ndarray, behaviour_logp: np.ndarray,
                      clip: float = BEHAVIOUR_CLIP) -> tuple[np.ndarray, float, float]:
    """Decoupled PPO's weights (Hilton et al. 2022, "Batch size-invariance for policy
    optimization") of transitions sampled by the behaviour policy and trained from the
    proximal one (the learner's weights when the update starts): min(pi_prox / pi_behav,
    clip), float32; with the approx KL(behaviour || proximal) and the fraction truncated."""
    log_w = proximal_logp.astype(np.float64) - behaviour_logp
    w = np.exp(np.minimum(log_w, 20.0))  # a far-tail action must not overflow
    return (np.minimum(w, clip).astype(np.float32), float(np.mean((w - 1.0) - log_w)),
            float(np.mean(w > clip)))
