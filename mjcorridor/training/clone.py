"""Behaviour cloning of the scripted controller on the mixture: a warm start for TransRL-G.

    mjcorridor clone --out runs/clone/transrl-g-clone.pt --rounds 30
    mjcorridor train --mixture --init-policy runs/clone/transrl-g-clone.pt ...

PPO from scratch on the mixture plateaus well below the scripted controller (0.40-0.49
against 0.755 on the held-out validation, results/training/transrl-g). This command gives
PPO a start at the scripted controller's level instead: a TransRL network in the unified
layout trained to fly as ``ScriptedPolicy`` does, by DAgger (Ross et al. 2011):

- round r flies the mixture's worlds (every family at zeta = --zeta) for --steps steps;
  each flying UAV takes the scripted action with probability 0.5^r and the network's
  deterministic one otherwise, and every visited observation is labelled with the scripted
  action (so later rounds teach the network to recover from its own mistakes);
- the newest --dataset labelled transitions are kept, and the network is fitted to them for
  --epochs passes: the squared distance between the acceleration of its Beta mode and the
  scripted one (divided by a_max^2), a pull of each Beta's concentration alpha + beta - 2
  toward --concentration (PPO needs a policy that still explores: the plateaued run's
  median is 24-42), and the value head to the discounted returns the round flew (GAE's
  returns with lambda = 1, the trainer's gamma and reward scale), so PPO starts with a
  critic that fits the policy;
- after every round the deterministic network flies the trainer's held-out validation
  (``mixture.validate``), and the file keeps the round that scored best.

The output is a policy checkpoint (``load_policy`` reads it, ``train --init-policy`` starts
from it); clone.csv beside it logs every round.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from mjcorridor import cli
from mjcorridor.batch import FLYING
from mjcorridor.config import BACKENDS
from mjcorridor.kinematics import action_to_acceleration
from mjcorridor.observations import layout, token_dim
from mjcorridor.policies import ScriptedPolicy
from mjcorridor.training import mixture
from mjcorridor.training.actor import Rollout, transitions
from mjcorridor.training.mixture import MixtureBatch, MixtureConfig
from mjcorridor.training.options import Args
from mjcorridor.transrl.checkpoint import env_config_to_dict, make_checkpoint, save_checkpoint
from mjcorridor.transrl.model import (
    ModelConfig,
    TransRLNet,
    TransRLPolicy,
    beta_mode,
    obs_to_tensors,
)

LOG_FIELDS = ("round", "expert_share", "transitions", "action_loss", "concentration_loss",
              "value_loss", "validation", "seconds")
"""The columns of clone.csv (one row per round)."""


@dataclass(frozen=True)
class CloneConfig:
    """The options of ``mjcorridor clone`` (see the module's docstring)."""

    rounds: int = 30
    steps: int = 64
    worlds: int = 64
    zeta: float = 1.0
    dataset: int = 600_000
    epochs: int = 3
    minibatch_size: int = 1024
    lr: float = 1e-3
    concentration: float = 20.0
    concentration_coef: float = 0.05
    vf_coef: float = 0.5
    validate_episodes: int = 64
    seed: int = 0
    backend: str = "numpy"

    def __post_init__(self) -> None:
        for name in ("rounds", "steps", "worlds", "dataset", "epochs", "minibatch_size",
                     "validate_episodes"):
            if getattr(self, name) < 1:
                raise ValueError(f"--{name.replace('_', '-')} must be >= 1, got "
                                 f"{getattr(self, name)}")
        if not 0.0 <= self.zeta <= 1.0:
            raise ValueError(f"--zeta must be in [0, 1], got {self.zeta}")
        for name in ("lr", "concentration"):
            if not 0.0 < getattr(self, name) < np.inf:
                raise ValueError(f"--{name} must be a finite number > 0, got "
                                 f"{getattr(self, name)}")
        for name in ("concentration_coef", "vf_coef"):
            if not 0.0 <= getattr(self, name) < np.inf:
                raise ValueError(f"--{name.replace('_', '-')} must be a finite number >= 0, "
                                 f"got {getattr(self, name)}")
        if self.backend not in BACKENDS:
            raise ValueError(f"--backend must be one of {', '.join(BACKENDS)}, got "
                             f"{self.backend!r}")


def mode_acceleration(alpha: torch.Tensor, beta: torch.Tensor, a_max: float) -> torch.Tensor:
    """The acceleration (M, 3) of the Beta mode: ``kinematics.action_to_acceleration`` in
    torch, differentiable."""
    x = beta_mode(alpha, beta)
    rho, theta, phi = x[:, 0] * a_max, x[:, 1] * torch.pi, (2.0 * x[:, 2] - 1.0) * torch.pi
    planar = rho * torch.sin(theta)
    return torch.stack([planar * torch.cos(phi), planar * torch.sin(phi),
                        rho * torch.cos(theta)], dim=-1)


class Dataset:
    """The newest `size` labelled transitions: own, tokens, mask, scripted acceleration and
    return, appended round by round (tokens padded to the widest round's count)."""

    def __init__(self, size: int):
        self.size, self.parts = size, []

    def add(self, part: dict[str, np.ndarray]) -> None:
        self.parts.append(part)
        while sum(len(p["own"]) for p in self.parts[1:]) >= self.size:
            self.parts.pop(0)

    def arrays(self) -> dict[str, np.ndarray]:
        width = max(p["tokens"].shape[1] for p in self.parts)
        out = {k: np.concatenate([p[k] for p in self.parts])[-self.size:]
               for k in ("own", "accel", "ret")}
        for key in ("tokens", "mask"):
            wide = [np.pad(p[key], [(0, 0), (0, width - p[key].shape[1])]
                           + [(0, 0)] * (p[key].ndim - 2)) for p in self.parts]
            out[key] = np.concatenate(wide)[-self.size:]
        return out


class Cloner:
    """The network, its optimiser, the mixture's worlds and the dataset of one cloning run."""

    def __init__(self, config: CloneConfig, mix: MixtureConfig | None = None):
        self.config, self.mix = config, mix or MixtureConfig()
        if config.worlds < self.mix.groups:
            raise ValueError(f"--worlds must be >= the mixture's {self.mix.groups} groups, "
                             f"got {config.worlds}")
        self.args = Args(mixture=True, backend=config.backend, seed=config.seed)
        self.env_config = mixture.mixture_env_config()
        flown = dataclasses.replace(self.env_config, backend=config.backend)
        self.a_max = self.env_config.limits.a_max
        torch.manual_seed(config.seed)
        a = self.args
        self.model_config = ModelConfig(token_dim=token_dim(self.env_config.observation),
                                        d_model=a.d_model, heads=a.heads, layers=a.layers,
                                        ff=a.ff, hidden=a.hidden)
        self.net = TransRLNet(self.model_config)
        self.opt = torch.optim.Adam(self.net.parameters(), lr=config.lr, eps=1e-5)
        self.expert = ScriptedPolicy(self.env_config)
        self.batch = MixtureBatch(self.mix, config.worlds, config.seed, flown, config.zeta)
        self.rng = np.random.default_rng(config.seed)
        self.data = Dataset(config.dataset)
        self.obs = self.batch.reset()[0]

    @torch.no_grad()
    def _value(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        (own, tokens, mask), lead = obs_to_tensors(obs)
        return self.net(own, tokens, mask)[0].numpy().reshape(lead)

    @torch.no_grad()
    def fly(self, expert_share: float) -> dict[str, np.ndarray]:
        """One round's labelled transitions: `steps` steps of every world, each flying UAV
        taking the scripted action with probability expert_share, else the network's
        deterministic one; labels are the scripted actions' accelerations."""
        c, a = self.config, self.args
        if self.batch.begin_rollout():
            self.obs = self.batch.reset()[0]
        w, n = self.batch.num_worlds, self.batch.num_uavs
        buf = Rollout(obs={k: np.zeros((c.steps, *v.shape), v.dtype)
                           for k, v in self.obs.items()},
                      **{name: np.zeros((c.steps, w, n), dtype)
                         for name, dtype in (("logp", np.float32), ("values", np.float32),
                                             ("rewards", np.float32), ("active", bool),
                                             ("terminated", bool), ("truncated", bool),
                                             ("final_values", np.float32))},
                      actions=np.zeros((c.steps, w, n, 3)))
        policy = TransRLPolicy(self.net)
        for step in range(c.steps):
            for k, v in self.obs.items():
                buf.obs[k][step] = v
            expert = self.expert.act(self.obs)
            flying = self.batch.status == FLYING
            own = policy.act({k: v[flying] for k, v in self.obs.items()})
            flown = expert.copy()
            mine = self.rng.random(int(flying.sum())) >= expert_share
            flown[flying] = np.where(mine[:, None], own, expert[flying])
            buf.actions[step] = expert
            buf.values[step] = self._value(self.obs)
            self.obs, rewards, term, trunc, info = self.batch.step(flown)
            buf.rewards[step] = rewards * a.reward_scale
            buf.active[step], buf.terminated[step], buf.truncated[step] = (
                info["active"], term, trunc)
            if trunc.any():
                done = np.flatnonzero(info["done_worlds"])
                buf.final_values[step, done] = np.where(
                    trunc[done], self._value(info["final_observation"]), 0.0)
        buf.next_values = self._value(self.obs)
        data = transitions(buf, a.gamma, 1.0)
        return {"own": data.own, "tokens": data.tokens, "mask": data.mask, "ret": data.ret,
                "accel": action_to_acceleration(data.actions.astype(np.float64),
                                                self.a_max).astype(np.float32)}

    def fit(self) -> dict[str, float]:
        """`epochs` passes over the dataset; the mean of each loss term over the last."""
        c = self.config
        data = {k: torch.as_tensor(v) for k, v in self.data.arrays().items()}
        size = len(data["own"])
        kappa = float(np.log1p(c.concentration))
        sums = {}
        for _ in range(c.epochs):
            sums = {"action_loss": 0.0, "concentration_loss": 0.0, "value_loss": 0.0}
            order = torch.as_tensor(self.rng.permutation(size))
            for start in range(0, size, c.minibatch_size):
                rows = order[start:start + c.minibatch_size]
                value, alpha, beta = self.net(data["own"][rows], data["tokens"][rows],
                                              data["mask"][rows])
                accel = mode_acceleration(alpha, beta, self.a_max)
                terms = {"action_loss": ((accel - data["accel"][rows]) ** 2).sum(-1).mean()
                         / self.a_max ** 2,
                         "concentration_loss": ((torch.log1p(alpha + beta - 2.0) - kappa) ** 2
                                                ).mean(),
                         "value_loss": ((value - data["ret"][rows]) ** 2).mean()}
                loss = (terms["action_loss"] + c.concentration_coef * terms["concentration_loss"]
                        + c.vf_coef * terms["value_loss"])
                self.opt.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(self.net.parameters(), self.args.max_grad_norm)
                self.opt.step()
                for k, v in terms.items():
                    sums[k] += float(v.detach()) * len(rows) / size
        return sums

    def validate(self) -> float:
        return mixture.validate(TransRLPolicy(self.net), self.mix, self.env_config,
                                self.config.validate_episodes, self.config.backend)

    def checkpoint(self, rounds: int, best: float) -> dict:
        """The policy checkpoint of the network as it is now."""
        return make_checkpoint(
            "policy", model=self.net.state_dict(),
            model_config=dataclasses.asdict(self.model_config),
            env_config=env_config_to_dict(self.env_config),
            layout=layout(self.env_config.observation),
            args={**dataclasses.asdict(self.args), "clone": dataclasses.asdict(self.config)},
            counters={"updates": 0, "global_step": 0, "transitions": 0,
                      "clone_rounds": rounds, "best_validation": best})


def run(config: CloneConfig, out: Path, progress: bool = True,
        mix: MixtureConfig | None = None) -> dict:
    """Clone for config.rounds rounds on `mix` (default: the trainer's mixture); writes `out`
    (the best round's policy) and clone.csv beside it; returns the last row of the log and
    the best validation."""
    cloner = Cloner(config, mix)
    log = out.with_name("clone.csv")
    best, row = -1.0, {}
    start = time.perf_counter()
    with open(log, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=LOG_FIELDS)
        writer.writeheader()
        for r in tqdm(range(config.rounds), desc="clone", disable=not progress):
            share = 0.5 ** r
            cloner.data.add(cloner.fly(share))
            losses = cloner.fit()
            score = cloner.validate()
            row = {"round": r + 1, "expert_share": share,
                   "transitions": sum(len(p["own"]) for p in cloner.data.parts),
                   **losses, "validation": score,
                   "seconds": round(time.perf_counter() - start, 1)}
            writer.writerow(row)
            f.flush()
            if score > best:
                best = score
                save_checkpoint(out, cloner.checkpoint(r + 1, best))
    return {**row, "best_validation": best}


def build_parser() -> argparse.ArgumentParser:
    parser = cli.ArgumentParser(prog="mjcorridor clone", description=__doc__.split("\n\n")[0]
                                + "\n\n" + __doc__.split("\n\n", 2)[2])
    defaults = CloneConfig()
    parser.add_argument("--out", type=Path, required=True,
                        help="the policy file to write (.pt); clone.csv goes beside it")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace an existing --out (default: refuse)")
    for f in dataclasses.fields(CloneConfig):
        if f.name == "backend":
            parser.add_argument("--backend", choices=BACKENDS, default=defaults.backend,
                                help="how the worlds step (numba: compiled, the same results)")
            continue
        parser.add_argument("--" + f.name.replace("_", "-"), type=type(f.default),
                            default=f.default, help=OPTION_HELP[f.name])
    parser.add_argument("--no-progress", dest="progress", action="store_false",
                        help="no progress bar")
    return parser


OPTION_HELP = {
    "rounds": "DAgger rounds (round r flies the scripted action with probability 0.5^r)",
    "steps": "env steps of every world per round",
    "worlds": "worlds flown at once (split among the mixture's groups)",
    "zeta": "the mixture's curriculum level of the families flown (1: the whole mixture)",
    "dataset": "labelled transitions kept (the newest)",
    "epochs": "passes over the dataset after each round",
    "minibatch_size": "transitions per gradient step",
    "lr": "Adam learning rate",
    "concentration": "alpha + beta - 2 that each Beta is pulled toward",
    "concentration_coef": "weight of that pull",
    "vf_coef": "weight of the value loss",
    "validate_episodes": "episodes of the held-out validation after each round",
    "seed": "seeds the worlds, the expert share draws and the network's initial weights",
}
"""The --help of each CloneConfig field."""


def main(argv: list[str] | None = None) -> dict:
    args = build_parser().parse_args(argv)
    options = {f.name: getattr(args, f.name) for f in dataclasses.fields(CloneConfig)}
    config = CloneConfig(**options)
    cli.writable_file(args.out, "--out", ".pt")
    if args.out.exists() and not args.overwrite:
        raise ValueError(f"--out {args.out} exists: choose another path or pass --overwrite")
    torch.set_num_threads(1)
    result = run(config, args.out, args.progress)
    print(f"best validation {result['best_validation']:.3f}: {args.out} "
          f"(log: {args.out.with_name('clone.csv')})")
    return result
