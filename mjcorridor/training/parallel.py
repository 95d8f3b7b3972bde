"""Data-parallel PPO on two processes (``--parallel data``): --sync's PPO on both cores.

The learner (rank 0, the trainer's process) and one partner process (rank 1) each own half
of the worlds (rank r flies worlds r, r + 2, ...: a --uav-mix stays mixed in both) and
run the same PPO in lockstep, with the same weights:

    learner:  rollout (its worlds) | step 1 | step 2 | ... | rollout | step 1 | ...
    partner:  rollout (its worlds) | step 1 | step 2 | ... | rollout | step 1 | ...

Each collects a rollout of its worlds and takes GAE over it; then every epoch both shuffle
their own transitions and split them into the same number of shares, ceil(M / minibatch
size) for the M transitions of both, and gradient step j is on the union of their j-th
shares: advantages normalised with the union's mean and std (exchanged once per epoch),
each side's loss summed over its rows and divided by the union's size, the partner's
gradient added to the learner's through shared memory, then the learner clips, takes the
Adam step and writes the weights back for the partner. There is no lag: every rollout is
collected with the weights it is trained from, as with --sync; what differs from --sync is
the order of float sums, minibatches of equal size (instead of full ones and a short
last one) and the curriculum, which moves between rollouts, from the finished episodes of
both (the learner's first), not within one.

Messages go through one pipe (learner -> partner: "collect" with the curriculum's zeta,
"update" with the number of shares; partner -> learner: its rollout's size, episodes and a
snapshot of its episodes and sampling RNG, then one message per gradient step); gradients
and weights go through one shared-memory block. The partner ignores Ctrl-C and SIGTERM (the
learner finishes the update under way with it, then stops) and exits when the pipe closes;
the learner kills it at the end and raises ``PartnerDied`` (one line) if it dies first.
"""

from __future__ import annotations

import math
import time
from multiprocessing import shared_memory

import numpy as np
import torch

from mjcorridor.config import EnvConfig
from mjcorridor.training.actor import (
    PART_SEED,
    ActorDied,
    Collector,
    Transitions,
    Worker,
    _from_pipe,
    _to_pipe,
    cpu_weights,
    ignore_stop_signals,
    report,
    transitions,
)
from mjcorridor.training.logs import STATS
from mjcorridor.training.options import Args
from mjcorridor.training.ppo import clipped_terms
from mjcorridor.transrl.model import ModelConfig, TransRLNet

PARTNER = 1
"""The partner's rank (the learner is rank 0)."""


class PartnerDied(ActorDied):
    """The partner process ended or failed before the run did (the message is one line)."""


def share_plan(order: np.ndarray, data: Transitions, parts: int
               ) -> list[tuple[np.ndarray, list[int] | None]]:
    """Split a permutation of the rows into `parts` shares of near-equal size (array_split),
    each sorted by neighbour count with its groups for the fast network (None without
    compacted tokens)."""
    return [data.share(rows) for rows in np.array_split(order, parts)]


def adv_moments(adv: np.ndarray, plan: list[tuple[np.ndarray, list[int] | None]]) -> np.ndarray:
    """(parts, 3) float64: each share's sum of advantages, sum of squares and size."""
    out = np.zeros((len(plan), 3))
    for j, (rows, _) in enumerate(plan):
        x = adv[rows].astype(np.float64)
        out[j] = x.sum(), (x * x).sum(), len(x)
    return out


def normaliser(moments: np.ndarray) -> tuple[float, float, int]:
    """Mean, std (unbiased, as torch.std) and size of a union from its summed moments."""
    total, squares, n = moments
    n = int(n)
    mean = total / n if n else 0.0
    var = max(squares - n * mean * mean, 0.0) / (n - 1) if n > 1 else 0.0
    return mean, math.sqrt(var), n


def share_loss(net: TransRLNet, args: Args, own, tokens, mask, actions, old_logp, adv, ret,
               groups: list[int] | None, mean: float, std: float, union: int
               ) -> tuple[torch.Tensor, torch.Tensor]:
    """One side's part of a gradient step on a union of `union` rows: (loss, STATS) summed
    over these rows and divided by the union's size, so that the two sides' parts add up to
    the PPO loss and statistics of the union (advantages normalised with its mean, std)."""
    adv = (adv - mean) / (std + 1e-8) if union > 1 else adv * 0.0
    surrogate, value, entropy, ratio, log_ratio = clipped_terms(
        net, own, tokens, mask, actions, old_logp, adv, args.clip, groups)
    policy, value_loss = surrogate.sum() / union, 0.5 * (value - ret).pow(2).sum() / union
    ent = entropy.sum() / union
    loss = policy + args.vf_coef * value_loss - args.ent_coef * ent
    with torch.no_grad():
        stats = torch.stack((policy, value_loss, ent, ((ratio - 1) - log_ratio).sum() / union,
                             ((ratio - 1).abs() > args.clip).float().sum() / union))
    return loss, stats


def lockstep_update(net: TransRLNet, args: Args, data: Transitions, rng: np.random.Generator,
                    parts: int, peer) -> list[torch.Tensor]:
    """Both sides' update loop: per epoch a shuffle, the union's advantage moments from the
    peer, then one gradient step per share (``peer.step``: the learner adds the partner's
    gradient and steps, the partner hands its gradient over and takes the new weights).
    Returns the union's STATS of every step."""
    tensors = [torch.as_tensor(x) for x in (data.own, data.tokens, data.mask, data.actions,
                                            data.logp, data.adv, data.ret)]
    params = list(net.parameters())
    stats = []
    for _ in range(args.epochs):
        plan = share_plan(rng.permutation(len(data)), data, parts)
        moments = adv_moments(data.adv, plan)
        union = moments + peer.moments(moments)
        order = torch.as_tensor(np.concatenate([rows for rows, _ in plan]))
        shuffled = [x[order] for x in tensors]
        start = 0
        for (rows, groups), both in zip(plan, union, strict=True):
            mean, std, size = normaliser(both)
            mb = [x[start:start + len(rows)] for x in shuffled]
            start += len(rows)
            net.zero_grad(set_to_none=False)
            if len(rows):
                loss, part = share_loss(net, args, *mb, groups, mean, std, size)
                loss.backward()
            else:  # no rows of this side in the share: a zero gradient
                for p in params:
                    p.grad = torch.zeros_like(p) if p.grad is None else p.grad
                part = torch.zeros(len(STATS))
            stats.append(peer.step(part))
    return stats


class SharedBlock:
    """The gradient (plus STATS) and the weights, flat float32 in one shared-memory block,
    viewed as one tensor per parameter."""

    def __init__(self, shapes: list[torch.Size], name: str | None = None):
        self.sizes = [math.prod(s) for s in shapes]
        total = sum(self.sizes)
        nbytes = 4 * (2 * total + len(STATS))
        self.memory = (shared_memory.SharedMemory(create=True, size=nbytes) if name is None
                       else shared_memory.SharedMemory(name=name))
        flat = torch.from_numpy(np.ndarray((2 * total + len(STATS),), np.float32,
                                           self.memory.buf))
        self.grad = [v.view(s) for v, s in zip(flat[:total].split(self.sizes), shapes,
                                                strict=True)]
        self.stats = flat[total:total + len(STATS)]
        self.weights = [v.view(s) for v, s in zip(flat[total + len(STATS):].split(self.sizes),
                                                   shapes, strict=True)]

    def close(self, unlink: bool = False) -> None:
        self.grad = self.stats = self.weights = None  # views of the buffer go first
        self.memory.close()
        if unlink:
            self.memory.unlink()


class Partner(Worker):
    """The learner's handle on the partner process: ``collect(zeta)`` starts its rollout,
    ``receive()`` waits for it (its size, episodes, safety filter counts, snapshot and
    collection seconds),
    ``update(parts, index)`` starts its side of the update, and the learner's side runs
    ``lockstep_update`` with this as the peer (``moments``, ``step``)."""

    name, died = "partner", PartnerDied

    def __init__(self, args: Args, env_config: EnvConfig, model_config: ModelConfig,
                 net: TransRLNet, snapshot: dict | None, reset_seed: int | None):
        self.params = list(net.parameters())
        self.block = SharedBlock([p.shape for p in self.params])
        super().__init__(_partner_main, {
            "args": args, "env_config": env_config, "model_config": model_config,
            "weights": {k: v.numpy() for k, v in cpu_weights(net).items()},
            "snapshot": None if snapshot is None else _to_pipe(snapshot),
            "reset_seed": None if reset_seed is None else reset_seed + PART_SEED,
            "block": self.block.memory.name})
        self.opt: torch.optim.Optimizer | None = None  # the learner's, set by the trainer
        self.max_grad_norm = args.max_grad_norm

    def collect(self, zeta: float) -> None:
        self._send(("collect", zeta))

    def receive(self) -> tuple[int, list[dict], np.ndarray, dict, float]:
        _, size, episodes, safety, snapshot, seconds = self._receive()
        return size, episodes, safety, _from_pipe(snapshot), seconds

    def update(self, parts: int, index: int) -> None:
        self._send(("update", parts, index))

    # ------------------------------------------------------------------ the peer
    def moments(self, mine: np.ndarray) -> np.ndarray:
        theirs = self._receive()[1]
        self._send(("moments", mine))
        return theirs

    def step(self, part: torch.Tensor) -> torch.Tensor:
        """The learner's side of a gradient step: the partner's gradient added to its own,
        clipped, one Adam step, the weights written back; the union's STATS."""
        self._receive()
        torch._foreach_add_([p.grad for p in self.params], self.block.grad)
        torch.nn.utils.clip_grad_norm_(self.params, self.max_grad_norm, foreach=True)
        self.opt.step()
        with torch.no_grad():
            torch._foreach_copy_(self.block.weights, self.params)
        stats = part + self.block.stats
        self._send(("weights",))
        return stats

    def close(self) -> None:
        """End the partner (mid-rollout or mid-update: neither is needed) and free the
        shared block."""
        super().close()
        self.block.close(unlink=True)


class _PartnerPeer:
    """The partner's side of ``lockstep_update``: moments and gradients to the learner,
    the new weights back."""

    def __init__(self, conn, block: SharedBlock, net: TransRLNet):
        self.conn, self.block = conn, block
        self.params = list(net.parameters())

    def moments(self, mine: np.ndarray) -> np.ndarray:
        self.conn.send(("moments", mine))
        return self.conn.recv()[1]

    def step(self, part: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            torch._foreach_copy_(self.block.grad, [p.grad for p in self.params])
            self.block.stats.copy_(part)
        self.conn.send(("gradient",))
        self.conn.recv()
        with torch.no_grad():
            torch._foreach_copy_(self.params, self.block.weights)
        return part


def partner_rng(seed: int, update: int) -> np.random.Generator:
    """The partner's minibatch order of an update (a function of the seed and the update's
    index, so a checkpoint needs no RNG state of it)."""
    return np.random.default_rng((seed, PARTNER, update))


def _partner_main(conn, setup: dict) -> None:
    """The partner process: a Collector of rank 1 and its side of every update."""
    ignore_stop_signals()
    torch.set_num_threads(1)
    block = None
    try:
        args = setup["args"]
        net = TransRLNet(setup["model_config"])
        net.fast = True
        net.load_state_dict({k: torch.from_numpy(v) for k, v in setup["weights"].items()})
        block = SharedBlock([p.shape for p in net.parameters()], setup["block"])
        peer = _PartnerPeer(conn, block, net)
        torch.manual_seed(args.seed + PART_SEED * PARTNER)  # its action sampling
        collector = Collector(args, setup["env_config"], net, torch.device("cpu"),
                              part=(PARTNER, 2))
        if setup["snapshot"] is not None:
            collector.load(_from_pipe(setup["snapshot"]), setup["reset_seed"])
        elif setup["reset_seed"] is not None:
            collector.load({**collector.snapshot(), "env": None}, setup["reset_seed"])
        data = None
        while True:
            message = conn.recv()
            if message[0] == "collect":
                start = time.perf_counter()
                collector.set_zeta(message[1])
                data = transitions(collector.collect(), args.gamma, args.gae_lambda,
                                   compact=True)
                conn.send(("rollout", len(data), data.episodes, data.safety,
                           _to_pipe(collector.snapshot()), time.perf_counter() - start))
            else:  # "update"
                lockstep_update(net, args, data, partner_rng(args.seed, message[2]),
                                message[1], peer)
    except (EOFError, BrokenPipeError, ConnectionResetError):
        return  # the learner is gone or closed the pipe: nothing left to do
    except Exception as err:  # noqa: BLE001 - reported to the learner, in one line
        report(conn, err)
    finally:
        if block is not None:
            block.close()
