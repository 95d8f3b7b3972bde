"""The TransRL network (paper Fig. 2, eq. 14) and the policy wrapper used by env and evaluator.

H1 embeds the UAV's own state, H2 each neighbour token; a transformer encoder G runs over
the tokens (key-padding mask, plus a learned always-present "null" token so that a UAV with
no neighbours is well defined) and is pooled to a fixed size by masked mean and max. One
shared trunk F maps ``H1 ⊕ G`` to the state value and three Beta distributions (rho,
theta, phi), ``alpha, beta = softplus(.) + 1`` so every Beta is unimodal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from ..config import EnvConfig
from ..observations import SELF_DIM, TOKEN_DIM

ACTION_DIM = 3
ACTION_EPS = 1e-6  # actions are kept this far inside (0, 1) so log-probs stay finite


@dataclass(frozen=True)
class ModelConfig:
    """Sizes of the TransRL network (defaults chosen for CPU speed).

    d_model: width of the embeddings and of the encoder. heads: attention heads.
    layers: encoder blocks. ff: hidden width of each block's feed-forward part.
    hidden: width of the shared actor-critic trunk F (two layers).
    """

    self_dim: int = SELF_DIM
    token_dim: int = TOKEN_DIM
    d_model: int = 32
    heads: int = 2
    layers: int = 1
    ff: int = 64
    hidden: int = 128

    def __post_init__(self) -> None:
        for name in ("self_dim", "token_dim", "d_model", "heads", "ff", "hidden"):
            if getattr(self, name) < 1:
                raise ValueError(f"ModelConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.layers < 0:
            raise ValueError(f"ModelConfig.layers must be >= 0, got {self.layers}")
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

    def forward(self, x: torch.Tensor, keep: torch.Tensor) -> torch.Tensor:
        """x: (M, T, d_model); keep: (M, T) bool, True for real tokens."""
        m, t, d = x.shape
        q, k, v = self.qkv(self.norm1(x)).view(m, t, 3, self.heads, d // self.heads).unbind(2)
        attn_mask = keep[:, None, None, :]                                  # (M, 1, 1, T)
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

    def encode(self, own: torch.Tensor, tokens: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """own (M, SELF_DIM), tokens (M, K, TOKEN_DIM), mask (M, K) -> features (M, hidden)."""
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

    def forward(self, own: torch.Tensor, tokens: torch.Tensor,
                mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Returns value (M,), alpha (M, 3), beta (M, 3)."""
        h = self.encode(own, tokens, mask)
        ab = F.softplus(self.beta_head(h)) + 1.0
        return self.value_head(h).squeeze(-1), ab[:, :ACTION_DIM], ab[:, ACTION_DIM:]


def beta_mode(alpha: torch.Tensor, beta: torch.Tensor) -> torch.Tensor:
    """Mode (a - 1) / (a + b - 2) of Beta(a, b) with a, b >= 1 (the mean where a = b = 1)."""
    denom = alpha + beta - 2.0
    safe = denom > 1e-6
    return torch.where(safe, (alpha - 1.0) / torch.where(safe, denom, 1.0), 0.5)


def evaluate_actions(net: TransRLNet, own: torch.Tensor, tokens: torch.Tensor,
                     mask: torch.Tensor, actions: torch.Tensor):
    """Log-prob (M,), entropy (M,) and value (M,) of given actions (M, 3), as the PPO update
    sees them; ``sample_actions`` gets the rollout's from the same network and distribution."""
    value, alpha, beta = net(own, tokens, mask)
    dist = torch.distributions.Beta(alpha, beta)
    return dist.log_prob(actions).sum(-1), dist.entropy().sum(-1), value


def sample_actions(net: TransRLNet, own: torch.Tensor, tokens: torch.Tensor,
                   mask: torch.Tensor, deterministic: bool = False):
    """Actions (M, 3) in [ACTION_EPS, 1 - ACTION_EPS], their log-prob (M,) and value (M,)."""
    value, alpha, beta = net(own, tokens, mask)
    dist = torch.distributions.Beta(alpha, beta)
    action = beta_mode(alpha, beta) if deterministic else dist.sample()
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
        -> actions (..., 3) float64 in [0, 1] (Beta mode when deterministic, else a sample)."""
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
