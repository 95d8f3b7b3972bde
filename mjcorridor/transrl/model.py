"""The TransRL network (paper Fig. 2, eq. 14) and the policy wrapper used by env and evaluator.

H1 embeds the UAV's own state, H2 each neighbour token; a transformer encoder G runs over
the tokens (key-padding mask, plus a learned always-present "null" token so that a UAV with
no neighbours is well defined) and is pooled to a fixed size by masked mean and max. One
shared trunk F maps ``H1 ⊕ G`` to the state value and three Beta distributions (rho,
theta, phi), ``alpha, beta = softplus(.) + 1`` so every Beta is unimodal.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from ..config import EnvConfig, _integer
from ..observations import SELF_DIM, TOKEN_DIM, check_observation

ACTION_DIM = 3
ACTION_EPS = 1e-6  # actions are kept this far inside (0, 1) so log-probs stay finite
GROUPED_ROWS = 256  # the fast path groups batches of this many rows or more (faster there)
DETERMINISTIC = ("mode", "mean")
"""ModelConfig.deterministic's choices."""
QUADRATURE = 128
"""Gauss-Legendre nodes of ``expected_action``'s integrals over each Beta."""


@dataclass(frozen=True)
class ModelConfig:
    """Sizes of the TransRL network (defaults chosen for CPU speed).

    d_model: width of the embeddings and of the encoder. heads: attention heads.
    layers: encoder blocks. ff: hidden width of each block's feed-forward part.
    hidden: width of the shared actor-critic trunk F (two layers).
    deterministic: the policy's deterministic action, one of DETERMINISTIC: "mode" (each
      Beta's mode, the paper's) or "mean" (the action of the expected acceleration under
      the three Betas: ``expected_action``).
    """

    self_dim: int = SELF_DIM
    token_dim: int = TOKEN_DIM
    d_model: int = 32
    heads: int = 2
    layers: int = 1
    ff: int = 64
    hidden: int = 128
    deterministic: str = "mode"

    def __post_init__(self) -> None:
        _integer(self, "self_dim", "token_dim", "d_model", "heads", "ff", "hidden")
        if self.deterministic not in DETERMINISTIC:
            raise ValueError(f"ModelConfig.deterministic must be one of "
                             f"{', '.join(DETERMINISTIC)}, got {self.deterministic!r}")
        _integer(self, "layers", low=0)
        if self.d_model % self.heads:
            raise ValueError(f"ModelConfig.d_model={self.d_model} must be divisible by "
                             f"heads={self.heads}")


def _embedding(inp: int, out: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(inp, out), nn.LayerNorm(out), nn.ReLU())


class EncoderBlock(nn.Module):
    """Pre-LayerNorm self-attention block; padded keys get no attention weight."""

    def __init__(self, d_model: int, heads: int, ff: int):
        super().__init__()
        self.heads = heads
        self.norm1, self.norm2 = nn.LayerNorm(d_model), nn.LayerNorm(d_model)
        self.qkv = nn.Linear(d_model, 3 * d_model)
        self.proj = nn.Linear(d_model, d_model)
        self.ff = nn.Sequential(nn.Linear(d_model, ff), nn.ReLU(), nn.Linear(ff, d_model))

    def forward(self, x: torch.Tensor, keep: torch.Tensor | None = None) -> torch.Tensor:
        """x: (M, T, d_model); keep: (M, T) bool, True for real tokens (None: all are)."""
        m, t, d = x.shape
        q, k, v = self.qkv(self.norm1(x)).view(m, t, 3, self.heads, d // self.heads).unbind(2)
        attn_mask = None if keep is None else keep[:, None, None, :]        # (M, 1, 1, T)
        out = F.scaled_dot_product_attention(q.transpose(1, 2), k.transpose(1, 2),
                                             v.transpose(1, 2), attn_mask=attn_mask)
        x = x + self.proj(out.transpose(1, 2).reshape(m, t, d))
        return x + self.ff(self.norm2(x))


class TransRLNet(nn.Module):
    """V(s), Beta(alpha, beta) x 3 = F(H1(self) ⊕ G(H2(neighbours)))."""

    def __init__(self, config: ModelConfig | None = None):
        super().__init__()
        self.config = cfg = config or ModelConfig()
        self.h1 = _embedding(cfg.self_dim, cfg.d_model)
        self.h2 = _embedding(cfg.token_dim, cfg.d_model)
        self.null = nn.Parameter(torch.zeros(1, 1, cfg.d_model))
        self.blocks = nn.ModuleList(EncoderBlock(cfg.d_model, cfg.heads, cfg.ff)
                                    for _ in range(cfg.layers))
        self.pool_norm = nn.LayerNorm(2 * cfg.d_model)
        self.trunk = nn.Sequential(
            nn.Linear(3 * cfg.d_model, cfg.hidden), nn.LayerNorm(cfg.hidden), nn.Tanh(),
            nn.Linear(cfg.hidden, cfg.hidden), nn.LayerNorm(cfg.hidden), nn.Tanh())
        self.value_head = nn.Linear(cfg.hidden, 1)
        self.beta_head = nn.Linear(cfg.hidden, 2 * ACTION_DIM)
        # Small last layers: the value starts near 0 and every Beta near alpha = beta = 1.7.
        for head, gain in ((self.value_head, 1.0), (self.beta_head, 0.01)):
            nn.init.orthogonal_(head.weight, gain)
            nn.init.zeros_(head.bias)
        self.fast = False
        """The asynchronous trainer's formulation, faster on a CPU (1.3x to train): rows of
        256 or more are encoded in groups of equal neighbour count without padding, and the
        update's Beta terms are taken in closed form. The same function, equal within float
        rounding but not bit for bit, so it is off by default: the reference."""

    def encode(self, own: torch.Tensor, tokens: torch.Tensor, mask: torch.Tensor,
               groups: list[int] | None = None) -> torch.Tensor:
        """own (M, SELF_DIM), tokens (M, K, TOKEN_DIM), mask (M, K) -> features (M, hidden).

        groups (the fast path only): the rows are sorted by neighbour count, with their
        neighbours in the first columns, and groups[c] rows have c of them."""
        if self.fast and (groups is not None or len(own) >= GROUPED_ROWS):
            return self._encode_grouped(own, tokens, mask.bool(), groups)
        used = mask.bool().any(0)  # columns that are padding in every row change nothing: skip
        tokens, mask = tokens[:, used], mask[:, used].bool()
        null = torch.ones(len(mask), 1, dtype=torch.bool, device=mask.device)
        keep = torch.cat([null, mask], dim=1)                                        # (M, K'+1)
        x = torch.cat([self.null.expand(len(own), 1, -1), self.h2(tokens)], dim=1)  # (M,K'+1,d)
        for block in self.blocks:
            x = block(x, keep)
        w = keep.unsqueeze(-1).to(x.dtype)                                          # (M,K'+1,1)
        mean = (x * w).sum(1) / w.sum(1)
        top = x.masked_fill(~keep.unsqueeze(-1), float("-inf")).amax(1)
        pooled = self.pool_norm(torch.cat([mean, top], dim=-1))                      # (M, 2d)
        return self.trunk(torch.cat([self.h1(own), pooled], dim=-1))

    def _encode_grouped(self, own: torch.Tensor, tokens: torch.Tensor, mask: torch.Tensor,
                        groups: list[int] | None) -> torch.Tensor:
        """``encode`` by groups of rows with c neighbours, c + 1 tokens each (null first), no
        padding and no attention mask; rows with none share one null-token pass. Without
        `groups` the rows are sorted here (and put back in their order at the end)."""
        rows = None
        if groups is None:
            counts = mask.sum(1)
            first = torch.argsort((~mask).to(torch.uint8), dim=1, stable=True)
            rows = torch.argsort(counts, stable=True)
            tokens = torch.gather(tokens, 1, first.unsqueeze(-1).expand_as(tokens))[rows]
            groups = torch.bincount(counts, minlength=mask.shape[1] + 1).tolist()
        pooled, start = [], 0
        for c, size in enumerate(groups):
            if not size:
                continue
            x = self.null if c == 0 else torch.cat(
                [self.null.expand(size, 1, -1), self.h2(tokens[start:start + size, :c])], dim=1)
            start += size
            for block in self.blocks:
                x = block(x)
            pooled.append(torch.cat([x.mean(1), x.amax(1)], dim=-1).expand(size, -1))
        pooled = torch.cat(pooled)                                                   # (M, 2d)
        if rows is not None:
            pooled = pooled[torch.argsort(rows)]
        return self.trunk(torch.cat([self.h1(own), self.pool_norm(pooled)], dim=-1))

    def forward(self, own: torch.Tensor, tokens: torch.Tensor, mask: torch.Tensor,
                groups: list[int] | None = None
                ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Returns value (M,), alpha (M, 3), beta (M, 3) (groups: see ``encode``)."""
        h = self.encode(own, tokens, mask, groups)
        ab = F.softplus(self.beta_head(h)) + 1.0
        return self.value_head(h).squeeze(-1), ab[:, :ACTION_DIM], ab[:, ACTION_DIM:]


def beta_mode(alpha: torch.Tensor, beta: torch.Tensor) -> torch.Tensor:
    """Mode (a - 1) / (a + b - 2) of Beta(a, b) with a, b >= 1 (the mean where a = b = 1)."""
    denom = alpha + beta - 2.0
    safe = denom > 1e-6
    return torch.where(safe, (alpha - 1.0) / torch.where(safe, denom, 1.0), 0.5)


@functools.cache
def _quadrature() -> tuple[np.ndarray, np.ndarray]:
    """QUADRATURE Gauss-Legendre nodes on [0, 1] and their log-weights (computed once: about
    4 ms each, which every deterministic act would otherwise pay)."""
    nodes, weights = np.polynomial.legendre.leggauss(QUADRATURE)
    return (nodes + 1.0) / 2.0, np.log(weights / 2.0)


def expected_action(alpha: torch.Tensor, beta: torch.Tensor) -> torch.Tensor:
    """The action (M, 3) whose acceleration (eq. 13, a_max = 1) is the expected one under
    independent rho ~ Beta(alpha_0, beta_0), theta ~ Beta(alpha_1, beta_1), phi ~ Beta(alpha_2,
    beta_2): E[a] = E[rho] (E[sin theta] E[cos phi], E[sin theta] E[sin phi], E[cos theta]),
    each expectation a QUADRATURE-node Gauss-Legendre sum over the Beta density (self-
    normalised; alpha, beta >= 1 keep it bounded). Where a Beta is wide (an azimuth the
    policy is indifferent to) its mode points somewhere arbitrary at full strength, while
    the expectation averages the directions out."""
    nodes, log_weights = _quadrature()
    x = torch.as_tensor(nodes, dtype=alpha.dtype, device=alpha.device)
    log_w = torch.as_tensor(log_weights, dtype=alpha.dtype, device=alpha.device)
    log_p = torch.xlogy(alpha[..., None] - 1.0, x) + torch.xlogy(beta[..., None] - 1.0, 1.0 - x)
    p = torch.softmax(log_p + log_w, dim=-1)                               # (M, 3, Q)
    rho = (p[:, 0] * x).sum(-1)
    theta, phi = torch.pi * x, (2.0 * x - 1.0) * torch.pi
    sin_t, cos_t = (p[:, 1] * torch.sin(theta)).sum(-1), (p[:, 1] * torch.cos(theta)).sum(-1)
    sin_p, cos_p = (p[:, 2] * torch.sin(phi)).sum(-1), (p[:, 2] * torch.cos(phi)).sum(-1)
    accel = torch.stack([rho * sin_t * cos_p, rho * sin_t * sin_p, rho * cos_t], dim=-1)
    norm = torch.linalg.vector_norm(accel, dim=-1)
    polar = torch.arccos(torch.clamp(accel[:, 2] / torch.clamp(norm, min=1e-12), -1.0, 1.0))
    azimuth = torch.atan2(accel[:, 1], accel[:, 0])
    return torch.stack([torch.clamp(norm, max=1.0), polar / torch.pi,
                        (azimuth / torch.pi + 1.0) / 2.0], dim=-1)


def beta_terms(alpha: torch.Tensor, beta: torch.Tensor, x: torch.Tensor):
    """Log-density and entropy of Beta(alpha, beta) at x, elementwise, in closed form (what
    torch.distributions.Beta computes through a two-class Dirichlet)."""
    log_b = torch.lgamma(alpha) + torch.lgamma(beta) - torch.lgamma(alpha + beta)
    log_prob = torch.xlogy(alpha - 1.0, x) + torch.xlogy(beta - 1.0, 1.0 - x) - log_b
    entropy = (log_b - (alpha - 1.0) * torch.digamma(alpha) - (beta - 1.0) * torch.digamma(beta)
               + (alpha + beta - 2.0) * torch.digamma(alpha + beta))
    return log_prob, entropy


def evaluate_actions(net: TransRLNet, own: torch.Tensor, tokens: torch.Tensor,
                     mask: torch.Tensor, actions: torch.Tensor,
                     groups: list[int] | None = None):
    """Log-prob (M,), entropy (M,) and value (M,) of given actions (M, 3), as the PPO update
    sees them; ``sample_actions`` gets the rollout's from the same network and distribution
    (groups: see ``TransRLNet.encode``)."""
    value, alpha, beta = net(own, tokens, mask, groups)
    if net.fast:
        log_prob, entropy = beta_terms(alpha, beta, actions)
        return log_prob.sum(-1), entropy.sum(-1), value
    dist = torch.distributions.Beta(alpha, beta, validate_args=False)
    return dist.log_prob(actions).sum(-1), dist.entropy().sum(-1), value


def sample_actions(net: TransRLNet, own: torch.Tensor, tokens: torch.Tensor,
                   mask: torch.Tensor, deterministic: bool = False):
    """Actions (M, 3) in [ACTION_EPS, 1 - ACTION_EPS], their log-prob (M,) and value (M,);
    deterministic: the network's ModelConfig.deterministic action (mode or mean)."""
    value, alpha, beta = net(own, tokens, mask)
    dist = torch.distributions.Beta(alpha, beta, validate_args=False)
    if not deterministic:
        action = dist.sample()
    elif net.config.deterministic == "mean":
        action = expected_action(alpha, beta)
    else:
        action = beta_mode(alpha, beta)
    action = action.clamp(ACTION_EPS, 1.0 - ACTION_EPS)
    return action, dist.log_prob(action).sum(-1), value


def obs_to_tensors(obs: dict[str, np.ndarray], device: torch.device | str = "cpu"):
    """Flatten the leading dims of an observation dict.

    Returns ((own (M, SELF_DIM), tokens (M, K, TOKEN_DIM), mask (M, K) bool), leading shape).
    """
    own, tokens, mask = (np.asarray(obs[k]) for k in ("self", "neighbors", "mask"))
    lead = own.shape[:-1]
    if tokens.shape[:-2] != lead or mask.shape != tokens.shape[:-1]:
        raise ValueError(f"observation shapes do not fit together: self {own.shape}, "
                         f"neighbors {tokens.shape}, mask {mask.shape}")
    flat = (torch.as_tensor(own, dtype=torch.float32).reshape(-1, own.shape[-1]),
            torch.as_tensor(tokens, dtype=torch.float32).reshape(-1, *tokens.shape[-2:]),
            torch.as_tensor(mask).reshape(-1, mask.shape[-1]).bool())
    return tuple(t.to(device) for t in flat), lead


class TransRLPolicy:
    """A trained TransRL network behind the policy interface ``act(obs, deterministic)``."""

    def __init__(self, net: TransRLNet, device: torch.device | str = "cpu",
                 layout: dict | None = None, env_config: EnvConfig | None = None):
        self.net, self.device = net, torch.device(device)
        self.layout, self.env_config = layout, env_config  # what it was trained on, if known

    @torch.no_grad()
    def act(self, obs: dict[str, np.ndarray], deterministic: bool = True) -> np.ndarray:
        """obs: "self" (..., SELF_DIM), "neighbors" (..., K, TOKEN_DIM), "mask" (..., K)
        -> actions (..., 3) float64 in [0, 1] (when deterministic the network's
        ModelConfig.deterministic action, the Beta mode or the expected acceleration's; else a
        sample)."""
        check_observation(obs, "the policy's act")
        (own, tokens, mask), lead = obs_to_tensors(obs, self.device)
        cfg = self.net.config
        if own.shape[-1] != cfg.self_dim or tokens.shape[-1] != cfg.token_dim:
            raise ValueError(f"observation has self dim {own.shape[-1]} and token dim "
                             f"{tokens.shape[-1]}, the policy expects {cfg.self_dim} and "
                             f"{cfg.token_dim}")
        if own.shape[0] == 0:
            return np.zeros((*lead, ACTION_DIM))
        action, _, _ = sample_actions(self.net, own, tokens, mask, deterministic)
        return action.cpu().double().numpy().reshape(*lead, ACTION_DIM)
