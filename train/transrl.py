"""Train TransRL-n: PPO-GAE with shared parameters over UAVs and the paper's curriculum.

    python -m train.transrl --corridors 4 --out runs/transrl-4

Reads top to bottom: the Trainer (rollout -> PPO update -> validation -> checkpoints), the
training loop, main. The options are ``train/options.py`` (``--help`` lists them), the
curriculum and GAE ``train/ppo.py``, the CSV/TensorBoard logging and Fig. 3 ``train/logs.py``.
Time is counted in env steps (one step of one world, all its UAVs at once, as the paper's
"time steps"); every UAV that flew in a step gives one PPO transition. Rollouts run on numpy
in ``CorridorBatch`` (many worlds, auto-reset); the network runs on ``--device``.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from mjcorridor import cli
from mjcorridor.batch import ARRIVED, FLYING, STATUS_NAMES, CorridorBatch
from mjcorridor.config import EnvConfig, ObservationConfig
from mjcorridor.evaluate import evaluate
from mjcorridor.observations import layout
from mjcorridor.rewards import TERMS
from mjcorridor.transrl.checkpoint import (
    arrays_to_tensors,
    env_config_from_dict,
    env_config_to_dict,
    load_checkpoint,
    make_checkpoint,
    save_checkpoint,
    tensors_to_arrays,
)
from mjcorridor.transrl.model import (
    ModelConfig,
    TransRLNet,
    TransRLPolicy,
    evaluate_actions,
    obs_to_tensors,
    sample_actions,
)
from train.logs import Logger, plot_fig3, summary
from train.options import RESUME_OVERRIDES, Args, check_args, parse_args
from train.ppo import Curriculum, compute_gae


@dataclass
class Rollout:
    """Per-step arrays of one rollout, (T, W, N, ...), and the episode statistics."""

    obs: dict[str, np.ndarray]
    actions: np.ndarray
    logp: np.ndarray
    values: np.ndarray
    rewards: np.ndarray
    active: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    final_values: np.ndarray
    next_values: np.ndarray | None = None
    episodes: list[dict] = field(default_factory=list)


class Trainer:
    """Owns the batch, the network, the optimiser and the curriculum; one PPO update at a time."""

    def __init__(self, args: Args, env_config: EnvConfig):
        self.args, self.env_config = args, env_config
        self.device = torch.device(args.device)
        self.model_config = ModelConfig(d_model=args.d_model, heads=args.heads,
                                        layers=args.layers, ff=args.ff, hidden=args.hidden)
        torch.manual_seed(args.seed)
        self.net = TransRLNet(self.model_config).to(self.device)
        self.opt = torch.optim.Adam(self.net.parameters(), lr=args.lr, eps=1e-5)
        self.curriculum = Curriculum(args.zeta_start, args.zeta_step, args.promote_rate,
                                     args.promote_window)
        self.rng = np.random.default_rng(args.seed)
        self.batch = CorridorBatch(num_worlds=args.num_worlds, num_uavs=args.num_uavs,
                                   route=args.corridors, mode=args.mode, seed=args.seed,
                                   config=env_config, difficulty=self.curriculum.zeta,
                                   auto_reset=True)
        self.obs, _ = self.batch.reset()
        shape = (args.num_worlds, args.num_uavs)
        self.ep_return, self.ep_discount = np.zeros(shape), np.ones(shape)
        self.ep_terms = np.zeros((*shape, len(TERMS)))
        self.world_zeta = np.full(args.num_worlds, self.curriculum.zeta)
        self.updates, self.global_step = 0, 0
        self.time_collect = self.time_update = 0.0
        self.transitions = 0
        self.best = -1.0  # best validation arrival rate so far

    # ------------------------------------------------------------------ rollout
    @torch.no_grad()
    def _policy(self, obs: dict[str, np.ndarray]):
        """Sampled actions (W, N, 3), log-probs and values (W, N) of the flying UAVs; the rows
        of the others (ended, waiting for their world to reset) are left at 0.5 / 0."""
        w, n = obs["mask"].shape[:2]
        rows = np.flatnonzero(self.batch.status.reshape(-1) == FLYING)
        actions, logp, values = np.full((w * n, 3), 0.5), np.zeros(w * n), np.zeros(w * n)
        sub = {k: v.reshape(w * n, *v.shape[2:])[rows] for k, v in obs.items()}
        (own, tokens, mask), _ = obs_to_tensors(sub, self.device)
        if len(rows):
            action, lp, value = sample_actions(self.net, own, tokens, mask)
            actions[rows], logp[rows] = action.cpu().double().numpy(), lp.cpu().numpy()
            values[rows] = value.cpu().numpy()
        return actions.reshape(w, n, 3), logp.reshape(w, n), values.reshape(w, n)

    @torch.no_grad()
    def _value(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        (own, tokens, mask), lead = obs_to_tensors(obs, self.device)
        return self.net(own, tokens, mask)[0].cpu().numpy().reshape(lead)

    def collect(self) -> Rollout:
        a, t = self.args, self.args.rollout_steps
        buf = Rollout(obs={k: np.zeros((t, *v.shape), v.dtype) for k, v in self.obs.items()},
                      **{name: np.zeros((t, a.num_worlds, a.num_uavs), dtype)
                         for name, dtype in (("logp", np.float32), ("values", np.float32),
                                             ("rewards", np.float32), ("active", bool),
                                             ("terminated", bool), ("truncated", bool),
                                             ("final_values", np.float32))},
                      actions=np.zeros((t, a.num_worlds, a.num_uavs, 3)))
        for step in range(t):
            for k, v in self.obs.items():
                buf.obs[k][step] = v
            buf.actions[step], buf.logp[step], buf.values[step] = self._policy(self.obs)
            self.obs, rewards, term, trunc, info = self.batch.step(buf.actions[step])
            buf.rewards[step] = rewards * a.reward_scale
            buf.active[step], buf.terminated[step], buf.truncated[step] = (
                info["active"], term, trunc)
            if trunc.any():  # truncated UAVs end their world: V of its final observation
                done = np.flatnonzero(info["done_worlds"])
                buf.final_values[step, done] = np.where(
                    trunc[done], self._value(info["final_observation"]), 0.0)
            self._track(rewards, info, buf.episodes)
        buf.next_values = self._value(self.obs)
        self.global_step += t * a.num_worlds
        return buf

    def _track(self, rewards: np.ndarray, info: dict, episodes: list[dict]) -> None:
        """Per-UAV discounted returns and reward terms; finished worlds feed the curriculum."""
        active = info["active"]
        self.ep_return += self.ep_discount * rewards * active
        self.ep_discount = np.where(active, self.ep_discount * self.args.gamma, self.ep_discount)
        self.ep_terms += np.stack([info["reward_terms"][k] for k in TERMS], axis=-1)
        done = np.flatnonzero(info["done_worlds"])
        if not len(done):
            return
        status = info["final_status"]                     # (D, N), the rows of `done`
        for j, w in enumerate(done):
            episodes.append({"zeta": self.world_zeta[w], "return": self.ep_return[w].mean(),
                             "arrival": float(np.mean(status[j] == ARRIVED)),
                             "status": np.bincount(status[j], minlength=len(STATUS_NAMES)),
                             "terms": self.ep_terms[w].mean(axis=0)})
        current = self.world_zeta[done] == self.curriculum.zeta
        self.curriculum.record(np.mean(status[current] == ARRIVED, axis=1))
        self.ep_return[done], self.ep_discount[done], self.ep_terms[done] = 0.0, 1.0, 0.0
        self.world_zeta[done] = self.batch.difficulty
        self.batch.difficulty = self.curriculum.zeta

    # ------------------------------------------------------------------ update
    def update(self, buf: Rollout, progress: float) -> dict[str, float]:
        """One PPO update on buf; progress in [0, 1] is how much of the run is done."""
        a = self.args
        adv, ret = compute_gae(buf.rewards, buf.values, buf.active, buf.terminated,
                               buf.truncated, buf.final_values, buf.next_values, a.gamma,
                               a.gae_lambda)
        idx = np.flatnonzero(buf.active.reshape(-1))
        if a.anneal_lr:
            for group in self.opt.param_groups:
                group["lr"] = a.lr * max(1.0 - progress, 0.0)

        def flat(x: np.ndarray) -> torch.Tensor:
            x = torch.as_tensor(x.reshape(-1, *x.shape[3:])[idx], device=self.device)
            return x.bool() if x.dtype == torch.int8 else x.float()

        own, tokens, mask = (flat(buf.obs[k]) for k in ("self", "neighbors", "mask"))
        actions, old_logp, advs, rets = (flat(x) for x in (buf.actions, buf.logp, adv, ret))
        stats: dict[str, list[float]] = {k: [] for k in ("policy_loss", "value_loss", "entropy",
                                                         "approx_kl", "clip_fraction")}
        for _ in range(a.epochs):
            order = self.rng.permutation(len(idx))
            for start in range(0, len(idx), a.minibatch_size):
                mb = torch.as_tensor(order[start:start + a.minibatch_size], device=self.device)
                self._minibatch(own[mb], tokens[mb], mask[mb], actions[mb], old_logp[mb],
                                advs[mb], rets[mb], stats)
        self.updates += 1
        self.transitions += len(idx)
        return {k: float(np.mean(v)) for k, v in stats.items()}

    def _minibatch(self, own, tokens, mask, actions, old_logp, adv, ret, stats) -> None:
        a = self.args
        logp, entropy, value = evaluate_actions(self.net, own, tokens, mask, actions)
        log_ratio = logp - old_logp
        ratio = log_ratio.clamp(max=20.0).exp()  # a far-tail old action must not overflow
        adv = (adv - adv.mean()) / (adv.std() + 1e-8) if len(adv) > 1 else adv * 0.0
        policy_loss = torch.max(-adv * ratio,
                                -adv * ratio.clamp(1 - a.clip, 1 + a.clip)).mean()
        value_loss = 0.5 * (value - ret).pow(2).mean()
        loss = policy_loss + a.vf_coef * value_loss - a.ent_coef * entropy.mean()
        self.opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.net.parameters(), a.max_grad_norm)
        self.opt.step()
        with torch.no_grad():
            for name, x in (("policy_loss", policy_loss), ("value_loss", value_loss),
                            ("entropy", entropy.mean()),
                            ("approx_kl", ((ratio - 1) - log_ratio).mean()),
                            ("clip_fraction", ((ratio - 1).abs() > a.clip).float().mean())):
                stats[name].append(float(x))

    def validate(self) -> float:
        """Per-UAV arrival rate of the deterministic policy on test-mode routes."""
        a = self.args
        policy = TransRLPolicy(self.net, self.device)
        return evaluate(policy, route=a.corridors, num_uavs=a.num_uavs,
                        episodes=a.validate_episodes, mode=a.mode, seed=a.seed, test=True,
                        config=self.env_config,
                        num_worlds=min(a.validate_episodes, 250)).arrival_rate

    # ------------------------------------------------------------------ checkpoints
    def checkpoint(self) -> dict:
        """A training checkpoint: everything needed to resume, and the policy."""
        env = None
        if self.args.mode == "kinematic":  # MuJoCo's state is not saved: physics restarts
            env = arrays_to_tensors({
                "batch": self.batch.state_dict(), "ep_return": self.ep_return,
                "ep_discount": self.ep_discount, "ep_terms": self.ep_terms,
                "world_zeta": self.world_zeta})
        return make_checkpoint(
            "training", model=self.net.state_dict(), optimizer=self.opt.state_dict(),
            model_config=dataclasses.asdict(self.model_config),
            env_config=env_config_to_dict(self.env_config),
            layout=layout(self.env_config.observation), args=dataclasses.asdict(self.args),
            curriculum=self.curriculum.state(),
            counters={"updates": self.updates, "global_step": self.global_step,
                      "transitions": self.transitions, "best_validation": self.best},
            rng={"numpy": self.rng.bit_generator.state, "torch": torch.get_rng_state(),
                 "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else []},
            env=env)

    def restore(self, ckpt: dict) -> None:
        """Continue from a training checkpoint; without its env state, episodes restart."""
        self.net.load_state_dict(ckpt["model"])
        self.opt.load_state_dict(ckpt["optimizer"])
        self.curriculum.load(ckpt["curriculum"])
        counters = ckpt["counters"]
        self.updates, self.global_step = counters["updates"], counters["global_step"]
        self.transitions, self.best = counters["transitions"], counters["best_validation"]
        self.rng.bit_generator.state = ckpt["rng"]["numpy"]
        torch.set_rng_state(ckpt["rng"]["torch"])
        if ckpt["rng"]["cuda"] and torch.cuda.is_available():
            torch.cuda.set_rng_state_all(ckpt["rng"]["cuda"])
        if ckpt["env"] is None:
            self.batch.difficulty = self.curriculum.zeta
            self.world_zeta[:] = self.curriculum.zeta
            self.obs, _ = self.batch.reset(seed=self.args.seed + self.updates)
            return
        env = tensors_to_arrays(ckpt["env"])
        self.batch.load_state_dict(env["batch"])
        self.obs = self.batch.observation()
        self.ep_return, self.ep_discount = env["ep_return"], env["ep_discount"]
        self.ep_terms, self.world_zeta = env["ep_terms"], env["world_zeta"]


# ---------------------------------------------------------------------- the loop
def train(trainer: Trainer, out: Path) -> dict:
    """Rollout -> update -> log -> checkpoint until total_steps or max_minutes."""
    args = trainer.args
    start = (trainer.updates, trainer.transitions)  # this process's share is measured
    logger = Logger(out, args.tensorboard)
    bar = tqdm(total=args.total_steps, initial=trainer.global_step, disable=not args.progress,
               unit="step", dynamic_ncols=True)
    began, deadline = time.perf_counter(), 60.0 * args.max_minutes

    def progress() -> float:
        by_time = (time.perf_counter() - began) / deadline if deadline else 0.0
        return max(trainer.global_step / args.total_steps, by_time)

    while (done := progress()) < 1.0:
        t0 = time.perf_counter()
        buf = trainer.collect()
        t1 = time.perf_counter()
        stats = trainer.update(buf, done)
        times = (t1 - t0, time.perf_counter() - t1)
        trainer.time_collect += times[0]
        trainer.time_update += times[1]
        validation = (trainer.validate() if args.validate_every
                      and trainer.updates % args.validate_every == 0 else float("nan"))
        row = logger.row(trainer, buf.episodes, stats, times)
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
    bar.close()
    logger.close()
    final = save_checkpoint(out / "checkpoints" / "final.pt", trainer.checkpoint())
    if logger.path.exists():
        plot_fig3(logger.path, out / "fig3.png", f"TransRL-{args.corridors}")
    return summary(trainer, final, start)


# ---------------------------------------------------------------------- main
def main(args: Args) -> dict:
    """Train; returns the final checkpoint path, curriculum state and throughput."""
    ckpt = load_checkpoint(args.resume, kind="training") if args.resume else None
    if ckpt is not None:
        args = Args(**{**ckpt["args"], **{k: getattr(args, k) for k in RESUME_OVERRIDES}})
        env_config = env_config_from_dict(ckpt["env_config"])
    else:
        env_config = EnvConfig(observation=ObservationConfig(lookahead=args.lookahead))
    check_args(args)
    torch.set_num_threads(args.threads)
    out = Path(args.out)
    (out / "checkpoints").mkdir(parents=True, exist_ok=True)
    trainer = Trainer(args, env_config)
    if ckpt is not None:
        trainer.restore(ckpt)
    return train(trainer, out)


if __name__ == "__main__":
    cli.run(lambda argv: main(parse_args(argv, description=__doc__.split("\n\n")[0])))
