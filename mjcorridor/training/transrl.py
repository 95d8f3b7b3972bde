"""Train TransRL-n: PPO-GAE with shared parameters over UAVs and the paper's curriculum.

    python -m train.transrl --corridors 4 --out runs/transrl-4
    python -m train.transrl --scenario htransrl-train --uav-mix 6,12,24,36 --out runs/obst

Reads top to bottom: the Trainer (rollouts -> PPO update -> validation -> checkpoints), the
training loop, main. The options are ``training/options.py`` (``--help`` lists them), rollout
collection and the actor process ``training/actor.py``, the curriculum and GAE ``training/ppo.py``,
the CSV/TensorBoard logging and Fig. 3 ``training/logs.py``.
Time is counted in env steps (one step of one world, all its UAVs at once, as the paper's
"time steps"); every UAV that flew in a step gives one PPO transition. Rollouts run on numpy
in ``CorridorBatch`` (many worlds, auto-reset). Two processes share the work
(``--parallel``): by default an actor process collects the next rollout while this one
updates on the last, with weights one update old (the ratio is taken against the
log-probabilities of the weights that collected it: ``training/actor.py``); with
``--parallel data`` this one and a partner process each collect half of the worlds and
take half of every gradient step, in lockstep, without lag (``training/parallel.py``); with
``--sync`` both take turns in this process, as before either existed (bit for bit). The
network is trained on ``--device``; the actor always runs it on the CPU.

A run's ``--out`` holds one run: a folder with an earlier run's files is refused unless
``--resume`` continues it (``progress.csv`` goes on from the checkpoint's update) or
``--overwrite`` replaces it. Ctrl-C or SIGTERM finishes the update under way, writes
``final.pt`` and ``fig3.png`` and exits with 130 or 143 and one line naming the checkpoint
(a second one stops at once). After its first and tenth updates a run prints when it
expects to end.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import math
import os
import shutil
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from mjcorridor.config import EnvConfig, PhysicsConfig
from mjcorridor.evaluate import evaluate
from mjcorridor.observations import layout, token_dim
from mjcorridor.scenarios import scenario
from mjcorridor.training import mixture
from mjcorridor.training.actor import (
    Actor,
    ActorDied,
    Collector,
    Rollout,
    Transitions,
    cpu_weights,
    training_route,
    transitions,
)
from mjcorridor.training.logs import STATS, Logger, expected_end, plot_fig3, summary
from mjcorridor.training.options import (
    DEFAULT_TOTAL_STEPS,
    RESUME_OVERRIDES,
    Args,
    check_args,
    parse_args,
    scheme,
    traffic_config,
    uav_counts,
)
from mjcorridor.training.parallel import Partner, lockstep_update
from mjcorridor.training.ppo import behaviour_weights, clipped_terms
from mjcorridor.transrl.checkpoint import (
    arrays_to_tensors,
    env_config_from_dict,
    env_config_to_dict,
    initial_state,
    load_checkpoint,
    make_checkpoint,
    save_checkpoint,
    tensors_to_arrays,
)
from mjcorridor.transrl.model import ModelConfig, TransRLNet, TransRLPolicy, evaluate_actions


class Trainer:
    """Owns the network, the optimiser and where rollouts come from (the collector in this
    process, with the partner process's half while ``partner_running``, or the actor
    process while ``actor_running``); one PPO update at a time."""

    def __init__(self, args: Args, env_config: EnvConfig):
        self.args, self.env_config = args, env_config
        self.device = torch.device(args.device)
        self.model_config = ModelConfig(token_dim=token_dim(env_config.observation),
                                        d_model=args.d_model, heads=args.heads,
                                        layers=args.layers, ff=args.ff, hidden=args.hidden,
                                        deterministic=args.deterministic)
        torch.manual_seed(args.seed)
        self.net = TransRLNet(self.model_config).to(self.device)
        self.scheme = scheme(args)
        # the same function, faster on a CPU; --sync keeps the reference, bit for bit
        self.net.fast = self.scheme != "sync" and self.device.type == "cpu"
        # one fused Adam kernel on a CPU (--sync: the reference's foreach Adam, bit for bit)
        kernel = {"fused": True} if self.net.fast else {"foreach": True}
        self.opt = torch.optim.Adam(self.net.parameters(), lr=args.lr, eps=1e-5, **kernel)
        self.rng = np.random.default_rng(args.seed)
        self.collector = Collector(args, env_config, self.net, self.device,
                                   part=(0, 2 if self.scheme == "data" else 1))
        self.actor: Actor | None = None       # while actor_running (--parallel actor)
        self.snapshot: dict | None = None     # the actor's state after its last rollout
        self.behaviour: dict | None = None    # the weights of the rollout being collected
        self.partner: Partner | None = None   # while partner_running (--parallel data)
        self.partner_snapshot: dict | None = None  # its state after its last rollout
        self.partner_size = 0                 # the transitions of its last rollout
        self.resume_point: dict | None = None  # a checkpoint of the last whole update
        self.reset_seed: int | None = None    # restored without episode state: reset with it
        self.updates, self.global_step, self.transitions = 0, 0, 0
        # seconds: the logger's TIMING, "spent", the loop's but validation and logging, and
        # "wall", the loop's whole (what an actor collects alongside)
        self.time = dict.fromkeys(("collect_s", "update_s", "wait_s", "validate_s", "spent",
                                   "wall"), 0.0)
        self.best = -1.0  # best validation arrival rate so far

    @property
    def curriculum(self):  # while the actor collects, the state of its last rollout
        return self.collector.curriculum

    @property
    def obs(self) -> dict[str, np.ndarray]:  # (the collector's: stale while the actor runs)
        return self.collector.obs

    # ------------------------------------------------------------------ rollouts
    def collect(self) -> Rollout:
        """One rollout in this process, with the current weights."""
        buf = self.collector.collect()
        self.global_step += self.args.rollout_steps * self.args.num_worlds
        return buf

    def running(self):
        """The context in which the run's second process works (none with --sync)."""
        if self.scheme == "data":
            return self.partner_running()
        if self.scheme == "actor":
            return self.actor_running()
        return contextlib.nullcontext()

    @contextlib.contextmanager
    def partner_running(self):
        """With the partner process flying the other half of the worlds and taking half of
        every gradient step (it starts with the current weights, from its snapshot)."""
        with Partner(self.args, self.env_config, self.model_config, self.net,
                     self.partner_snapshot, self.reset_seed) as partner:
            partner.opt = self.opt
            self.partner = partner
            try:
                yield
            finally:
                self.partner = None

    @contextlib.contextmanager
    def actor_running(self):
        """With the actor process collecting: it starts from the collector's state, with
        the weights of its first two rollouts queued (those a checkpoint resumes the
        rollout in flight with, then the current ones)."""
        current = cpu_weights(self.net)
        with Actor(self.args, self.env_config, self.model_config, self.collector.snapshot(),
                   self.reset_seed, compact=self.net.fast) as actor:
            self.actor = actor
            try:
                actor.send(self.behaviour or current)
                actor.send(current)
                yield
            finally:
                self.behaviour = actor.behaviour if actor.sent else self.behaviour
                self.actor = None

    def next_rollout(self) -> tuple[Rollout | Transitions, float, float]:
        """The next rollout to learn from and the seconds spent collecting it and waiting."""
        start = time.perf_counter()
        if self.partner is not None:
            return self._next_rollouts()
        if self.actor is None:
            return self.collect(), time.perf_counter() - start, 0.0
        data, self.snapshot, collect_s = self.actor.receive()
        self.curriculum.load(self.snapshot["curriculum"])
        self.global_step += self.args.rollout_steps * self.args.num_worlds
        return data, collect_s, time.perf_counter() - start

    def _next_rollouts(self) -> tuple[Transitions, float, float]:
        """Both halves' rollouts (data-parallel): this process's transitions, with the
        partner's episodes added and the curriculum moved by both."""
        self.resume_point = copy.deepcopy(self.checkpoint())
        self.partner.collect(self.curriculum.zeta)
        start = time.perf_counter()
        a = self.args
        data = transitions(self.collect(), a.gamma, a.gae_lambda, compact=self.net.fast)
        collect_s = time.perf_counter() - start
        self.partner_size, episodes, safety, self.partner_snapshot, _ = self.partner.receive()
        data.episodes, data.safety = data.episodes + episodes, data.safety + safety
        self.collector.advance(data.episodes)
        return data, collect_s, time.perf_counter() - start - collect_s

    def resume_checkpoint(self) -> dict:
        """What a run that stops on a dead process saves: the state after the last whole
        update (data-parallel: the one before the update or rollouts it died in)."""
        return self.resume_point if self.resume_point is not None else self.checkpoint()

    def publish(self) -> None:
        """Send the actor the weights after this update, for the rollout after the one it
        is collecting (so every rollout is collected one update behind)."""
        if self.actor is not None:
            self.actor.send(cpu_weights(self.net))

    # ------------------------------------------------------------------ update
    def update(self, data: Rollout | Transitions, progress: float) -> dict[str, float]:
        """One PPO update on a rollout; progress in [0, 1] is how much of the run is done."""
        a = self.args
        if isinstance(data, Rollout):
            data = transitions(data, a.gamma, a.gae_lambda, compact=self.net.fast)
        weights, lag = None, {"lag_kl": 0.0, "lag_truncated": 0.0}  # --sync: no lag
        if data.adv is None:  # the actor's rollout, collected one update behind
            data, weights, lag = self._proximal(data)
        if a.anneal_lr:
            for group in self.opt.param_groups:
                group["lr"] = a.lr * max(1.0 - progress, 0.0)
        if self.partner is not None:
            total = len(data) + self.partner_size
            parts = max(1, math.ceil(total / a.minibatch_size))
            self.partner.update(parts, self.updates)
            stats = lockstep_update(self.net, a, data, self.rng, parts, self.partner)
            return self._finish(stats, total, lag)
        tensors = [torch.as_tensor(x, device=self.device) for x in (
            data.own, data.tokens, data.mask, data.actions, data.logp, data.adv, data.ret,
            *([] if weights is None else [weights]))]
        stats, size = [], a.minibatch_size
        for _ in range(a.epochs):
            order = self.rng.permutation(len(data))
            groups = data.group(order, size) if self.net.fast else None
            shuffled = [x[torch.as_tensor(order, device=self.device)] for x in tensors]
            for j, start in enumerate(range(0, len(data), size)):
                mb = [x[start:start + size] for x in shuffled]
                stats.append(self._minibatch(*mb[:7], mb[7] if len(mb) > 7 else None,
                                             groups[j] if groups else None))
        return self._finish(stats, len(data), lag)

    def _finish(self, stats: list[torch.Tensor], size: int, lag: dict) -> dict[str, float]:
        """Count the update of `size` transitions; the means of its minibatches' STATS."""
        self.updates += 1
        self.transitions += size
        rows = torch.stack(stats).tolist() if stats else [[float("nan")] * len(STATS)]
        columns = zip(*rows, strict=True)
        return {**{k: float(np.mean(v)) for k, v in zip(STATS, columns, strict=True)}, **lag}

    @torch.no_grad()
    def _proximal(self, data: Transitions) -> tuple[Transitions, np.ndarray, dict]:
        """Decoupled PPO for a rollout of the weights one update back: the trust region is
        centred on the current weights (the proximal policy: its log-probs take the place
        of the rollout's in the ratio, its values give GAE), and every transition is
        weighted by pi_proximal / pi_behaviour from the behaviour's log-probs (truncated)."""
        a = self.args
        logp, _, values = evaluate_actions(self.net, *(torch.as_tensor(x, device=self.device)
                                                       for x in (data.own, data.tokens,
                                                                 data.mask, data.actions)))
        logp = logp.cpu().numpy()
        weights, kl, truncated = behaviour_weights(logp, data.logp)
        data = dataclasses.replace(data.with_values(values.cpu().numpy(), a.gamma,
                                                    a.gae_lambda), logp=logp)
        return data, weights, {"lag_kl": kl, "lag_truncated": truncated}

    def _minibatch(self, own, tokens, mask, actions, old_logp, adv, ret, weights,
                   groups: list[int] | None) -> torch.Tensor:
        """One gradient step (old_logp: the rollout's, or the proximal policy's with the
        behaviour weights); returns the STATS of it (a tensor: no sync here)."""
        a = self.args
        adv = (adv - adv.mean()) / (adv.std() + 1e-8) if len(adv) > 1 else adv * 0.0
        surrogate, value, entropy, ratio, log_ratio = clipped_terms(
            self.net, own, tokens, mask, actions, old_logp, adv, a.clip, groups)
        policy_loss = (surrogate if weights is None else weights * surrogate).mean()
        value_loss = 0.5 * (value - ret).pow(2).mean()
        loss = policy_loss + a.vf_coef * value_loss - a.ent_coef * entropy.mean()
        self.opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.net.parameters(), a.max_grad_norm, foreach=True)
        self.opt.step()
        with torch.no_grad():
            return torch.stack((policy_loss, value_loss, entropy.mean(),
                                ((ratio - 1) - log_ratio).mean(),
                                ((ratio - 1).abs() > a.clip).float().mean()))

    def validate(self) -> float:
        """Per-UAV arrival rate of the deterministic policy on test-mode routes (of the
        scenario's route spec, with the largest UAV count of the mix); --mixture: its mean
        over the mixture's held-out families (training/mixture.py)."""
        a = self.args
        policy = TransRLPolicy(self.net, self.device)
        if a.mixture:
            return mixture.validate(policy, mixture.mixture_config(a), self.env_config,
                                    a.validate_episodes, a.backend)
        return evaluate(policy, route=training_route(a)[0], num_uavs=max(uav_counts(a)),
                        episodes=a.validate_episodes, mode=a.mode, seed=a.seed, test=True,
                        config=self.env_config, num_worlds=min(a.validate_episodes, 250),
                        progress=False).arrival_rate

    # ------------------------------------------------------------------ checkpoints
    def checkpoint(self) -> dict:
        """A training checkpoint: everything needed to resume, and the policy. The episode
        state ("env") is the collector's, or the actor's after its last rollout with the
        weights of the one it is collecting ("behaviour"), and the partner's half after its
        last rollout ("partner"): a resumed run goes on exactly."""
        snapshot = self.snapshot or self.collector.snapshot()
        env = snapshot["env"]
        if env is not None:  # None in physics mode: MuJoCo's state is not saved
            env = arrays_to_tensors(env)
            behaviour = self.actor.behaviour if self.actor is not None else self.behaviour
            if behaviour is not None:
                env["behaviour"] = behaviour
            if self.partner_snapshot is not None:
                env["partner"] = {"env": arrays_to_tensors(self.partner_snapshot["env"]),
                                  "torch": self.partner_snapshot["torch"]}
        return make_checkpoint(
            "training", model=self.net.state_dict(), optimizer=self.opt.state_dict(),
            model_config=dataclasses.asdict(self.model_config),
            env_config=env_config_to_dict(self.env_config),
            layout=layout(self.env_config.observation), args=dataclasses.asdict(self.args),
            curriculum=snapshot["curriculum"],
            counters={"updates": self.updates, "global_step": self.global_step,
                      "transitions": self.transitions, "best_validation": self.best},
            rng={"numpy": self.rng.bit_generator.state, "torch": snapshot["torch"],
                 "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else []},
            env=env)

    def restore(self, ckpt: dict) -> None:
        """Continue from a training checkpoint; without its env state (physics mode), or
        with one of another split of the worlds (a data-parallel checkpoint resumed with
        the actor or --sync, or the other way round), episodes restart."""
        self.net.load_state_dict(ckpt["model"])
        self.opt.load_state_dict(ckpt["optimizer"])
        counters = ckpt["counters"]
        self.updates, self.global_step = counters["updates"], counters["global_step"]
        self.transitions, self.best = counters["transitions"], counters["best_validation"]
        self.rng.bit_generator.state = ckpt["rng"]["numpy"]
        if ckpt["rng"]["cuda"] and torch.cuda.is_available():
            torch.cuda.set_rng_state_all(ckpt["rng"]["cuda"])
        env = dict(ckpt["env"]) if ckpt["env"] is not None else None
        self.behaviour = env.pop("behaviour", None) if env is not None else None
        partner = env.pop("partner", None) if env is not None else None
        if env is not None and (partner is not None) != (self.scheme == "data"):
            print(f"note: {ckpt_origin(partner)}; the episodes in progress restart")
            env = partner = None
        if partner is not None:
            self.partner_snapshot = {"env": tensors_to_arrays(partner["env"]),
                                     "curriculum": ckpt["curriculum"],
                                     "torch": partner["torch"]}
        self.reset_seed = None if env is not None else self.args.seed + self.updates
        self.collector.load({"env": tensors_to_arrays(env) if env is not None else None,
                             "curriculum": ckpt["curriculum"], "torch": ckpt["rng"]["torch"]},
                            self.reset_seed)


def ckpt_origin(partner: dict | None) -> str:
    """Why a checkpoint's episodes do not fit this run's split of the worlds."""
    return ("the checkpoint was written by the data-parallel trainer and this run is not "
            "data-parallel" if partner is not None else
            "the checkpoint was written by one process collecting all the worlds and this "
            "run is data-parallel")


# ---------------------------------------------------------------------- the loop
class RunStopped(KeyboardInterrupt):
    """SIGINT or SIGTERM stopped the run after a whole update, with final.pt and fig3.png
    written: ``signum`` and ``checkpoint`` say which and where (the message is one line)."""

    def __init__(self, signum: int, checkpoint: Path, updates: int):
        self.signum, self.checkpoint = signum, checkpoint
        super().__init__(f"stopped by {signal.Signals(signum).name} after update {updates}: "
                         f"the run is in {checkpoint}; continue it with --resume {checkpoint}")


class StopSignals:
    """While in use (in the main thread only: signals go there), the first SIGINT or SIGTERM
    asks the loop to stop after the update it is in (``signum``); a second one interrupts at
    once (KeyboardInterrupt, no final checkpoint). The earlier handlers come back after."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.signum: int | None = None
        self.previous: dict[int, object] = {}

    def _handle(self, signum: int, frame) -> None:
        if self.signum is not None:
            raise KeyboardInterrupt
        self.signum = signum
        os.write(2, f"\n{signal.Signals(signum).name}: stopping after this update (again: "
                    "at once, without a final checkpoint)\n".encode())

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is threading.main_thread():
            self.previous = {s: signal.signal(s, self._handle) for s in self.SIGNALS}
        return self

    def __exit__(self, *exc) -> None:
        for s, handler in self.previous.items():
            signal.signal(s, handler)


EXPECTED_END_AT = (1, 10)
"""This process's updates after which a run prints its expected end (the first one's rate
includes the start of the second process; by the tenth it has settled)."""


def one_update(trainer: Trainer, logger: Logger, bar: tqdm, out: Path, done: float) -> None:
    """The loop's body: the next rollout, an update on it, validation when due, the CSV
    row, the progress bar and the checkpoints due."""
    args = trainer.args
    t0 = time.perf_counter()
    data, collect_s, wait_s = trainer.next_rollout()
    t1 = time.perf_counter()
    stats = trainer.update(data, done)
    trainer.publish()
    t2 = time.perf_counter()
    validation = float("nan")
    if args.validate_every and trainer.updates % args.validate_every == 0:
        validation = trainer.validate()
    times = {"collect_s": collect_s, "update_s": t2 - t1, "wait_s": wait_s,
             "validate_s": time.perf_counter() - t2 if validation >= 0 else 0.0,
             "spent": t2 - t0}
    for k, v in times.items():
        trainer.time[k] += v
    row = logger.row(trainer, data.episodes, stats, times, data.safety)
    row["validation_arrival"] = validation
    logger.write(row)
    if validation > trainer.best:
        trainer.best = validation
        save_checkpoint(out / "checkpoints" / "best.pt", trainer.checkpoint())
    bar.update(args.rollout_steps * args.num_worlds)
    bar.set_postfix(zeta=f"{row['zeta']:.1f}", arrival=f"{row['arrival_rate']:.2f}",
                    sps=f"{row['env_steps_per_s']:.0f}")
    if args.checkpoint_every and trainer.updates % args.checkpoint_every == 0:
        save_checkpoint(out / "checkpoints" / f"update_{trainer.updates:06d}.pt",
                        trainer.checkpoint())


def train(trainer: Trainer, out: Path) -> dict:
    """Rollout -> update -> log -> checkpoint until total_steps or max_minutes, or SIGINT /
    SIGTERM: then the update under way is finished, final.pt and fig3.png are written and
    RunStopped names the checkpoint. If the actor or partner process dies, a checkpoint of
    the last whole update is written and ActorDied (or PartnerDied) names it."""
    args = trainer.args
    start = (trainer.updates, trainer.transitions)  # this process's share is measured
    first_step = trainer.global_step
    logger = Logger(out, args.tensorboard, trainer.updates, trainer.global_step)
    if logger.dropped:
        print(f"note: {logger.path} goes on after update {trainer.updates} (the checkpoint's); "
              f"its {logger.dropped} later rows were dropped")
    bar = tqdm(total=args.total_steps, initial=trainer.global_step, disable=not args.progress,
               unit="step", dynamic_ncols=True)
    began, deadline = time.perf_counter(), 60.0 * args.max_minutes

    def progress() -> float:
        by_time = (time.perf_counter() - began) / deadline if deadline else 0.0
        return max(trainer.global_step / args.total_steps, by_time)

    with StopSignals() as stop:
        try:
            with trainer.running():
                while stop.signum is None and (done := progress()) < 1.0:
                    t0 = time.perf_counter()
                    one_update(trainer, logger, bar, out, done)
                    trainer.time["wall"] += time.perf_counter() - t0
                    if trainer.updates - start[0] in EXPECTED_END_AT:
                        elapsed = time.perf_counter() - began
                        tqdm.write(expected_end(elapsed, trainer.global_step - first_step,
                                                args.total_steps - trainer.global_step,
                                                deadline - elapsed if deadline else None))
        except ActorDied as err:
            payload = trainer.resume_checkpoint()
            done_updates = payload["counters"]["updates"]
            path = save_checkpoint(out / "checkpoints" / f"update_{done_updates:06d}.pt",
                                   payload)
            raise type(err)(f"{err} during update {trainer.updates + 1}; the run stopped, "
                            f"resume with --resume {path}") from None
        finally:
            bar.close()
            logger.close()
        final = save_checkpoint(out / "checkpoints" / "final.pt", trainer.checkpoint())
        if logger.path.exists():
            plot_fig3(logger.path, out / "fig3.png", run_title(args))
    if stop.signum is not None:
        raise RunStopped(stop.signum, final, trainer.updates)
    return summary(trainer, final, start)


def run_title(args: Args) -> str:
    """What Fig. 3 calls the run."""
    if args.mixture:
        return "TransRL-G, mixture"
    return f"TransRL-{args.corridors}" if args.scenario is None else f"TransRL, {args.scenario}"


# ---------------------------------------------------------------------- main
def training_env_config(args: Args) -> EnvConfig:
    """The env config of a new run: the scenario's (or the defaults; --mixture: the
    mixture's base, in the unified layout), with --lookahead, the --physics preset and the
    --traffic schedule. (--backend is how the run's batches step, not part of the env a
    checkpoint records.)"""
    if args.mixture:
        config = mixture.mixture_env_config()
        return dataclasses.replace(config, observation=dataclasses.replace(
            config.observation, lookahead=args.lookahead))
    config = EnvConfig() if args.scenario is None else scenario(args.scenario).config
    return dataclasses.replace(
        config, physics=PhysicsConfig.preset(args.physics),
        observation=dataclasses.replace(config.observation, lookahead=args.lookahead),
        traffic=traffic_config(args))


NETWORK_OPTIONS = ("d_model", "heads", "layers", "ff", "hidden")
"""The options that an --init-policy checkpoint's model_config sets."""


def initial_policy(args: Args) -> tuple[Args, dict | None]:
    """(args, checkpoint) of --init-policy: the args with the checkpoint's network shape and
    lookahead, or (args, None) without it."""
    if args.init_policy is None:
        return args, None
    init = load_checkpoint(args.init_policy)
    observation = env_config_from_dict(init["env_config"]).observation
    return dataclasses.replace(args, lookahead=observation.lookahead,
                               **{k: init["model_config"][k] for k in NETWORK_OPTIONS}), init


def main(args: Args) -> dict:
    """Train; returns the final checkpoint path, curriculum state and throughput."""
    check_args(args)
    ckpt = load_checkpoint(args.resume, kind="training") if args.resume else None
    init = None
    if ckpt is not None:
        given = {k: getattr(args, k) for k in RESUME_OVERRIDES
                 if k != "total_steps" or args.total_steps is not None}
        args = Args(**{**ckpt["args"], **given})
        env_config = env_config_from_dict(ckpt["env_config"])
    else:
        if args.total_steps is None:
            args = dataclasses.replace(args, total_steps=DEFAULT_TOTAL_STEPS)
        args, init = initial_policy(args)
        env_config = training_env_config(args)
    check_args(args)
    state = initial_state(init, env_config) if init is not None else None
    out = Path(args.out)
    earlier = earlier_run(out)
    if earlier and args.resume is None and not args.overwrite:
        raise ValueError(f"--out {out} holds an earlier run ({', '.join(earlier)}): continue it "
                         f"with --resume {latest_checkpoint(out) or 'CHECKPOINT'}, replace it "
                         "with --overwrite, or choose another --out")
    torch.set_num_threads(args.threads)
    trainer = Trainer(args, env_config)
    if ckpt is not None:
        trainer.restore(ckpt)
    elif state is not None:
        trainer.net.load_state_dict(state)
    if args.overwrite:
        remove_run(out, earlier)
    (out / "checkpoints").mkdir(parents=True, exist_ok=True)
    return train(trainer, out)


RUN_FILES = ("progress.csv", "checkpoints", "tensorboard", "fig3.png")
"""What a run writes in its --out: a folder holding any of them (but an empty folder)
holds a run."""


def earlier_run(out: Path) -> list[str]:
    """The RUN_FILES that `out` holds; ValueError if out is a file."""
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file, not a folder")
    return [name for name in RUN_FILES if (out / name).exists()
            and not ((out / name).is_dir() and not any((out / name).iterdir()))]


def latest_checkpoint(out: Path) -> Path | None:
    """The newest checkpoint of a run folder but best.pt (what --resume would go on from)."""
    found = [p for p in (out / "checkpoints").glob("*.pt") if p.name != "best.pt"]
    return max(found, key=lambda p: p.stat().st_mtime) if found else None


def remove_run(out: Path, names: list[str]) -> None:
    """--overwrite: delete an earlier run's files (only those: other files stay)."""
    for name in names:
        path = out / name
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink()


def cli_main(argv: list[str] | None = None) -> dict:
    """The command line: a bad option is one ``error:`` line (exit 2), a dead actor or
    partner process one ``error:`` line naming the checkpoint to resume from (exit 1),
    SIGINT or SIGTERM one line naming the final checkpoint (exit 130 or 143: 128 + the
    signal's number)."""
    try:
        return main(parse_args(argv, description=__doc__.split("\n\n")[0]))
    except ActorDied as err:
        print(f"error: {err}", file=sys.stderr)
        raise SystemExit(1) from None
    except RunStopped as stopped:
        print(stopped, file=sys.stderr)
        raise SystemExit(128 + stopped.signum) from None
