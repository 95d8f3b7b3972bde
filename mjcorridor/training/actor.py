"""Rollout collection of the TransRL trainer, in the trainer's process or in an actor process.

``Collector`` owns the batch of worlds, the per-UAV episode bookkeeping and the curriculum,
and collects one rollout at a time with a network. With ``--sync`` the trainer calls it
in its own process, between two updates (the paper's loop, bit for bit as before the actor
existed). By default it runs in an actor process (``Actor``, one spawned process, torch
threads 1) that collects rollout k+1 while the learner updates on rollout k:

    learner:  update 1 (rollout 1) | update 2 (rollout 2) | update 3 (rollout 3) | ...
    actor:    rollout 2 (weights 0)| rollout 3 (weights 1)| rollout 4 (weights 2)| ...

so a rollout is collected with the weights of one update before the ones it is trained
on; the PPO ratio is taken against the log-probabilities of the weights that collected it
(the behaviour policy), as APPO does. The curriculum lives with the episodes, in the actor:
zeta changes within a rollout exactly as with ``--sync``.

Messages go through one pipe (a rollout's active transitions, float32, a few MB: 3 to 10 ms
to receive; shared memory was not worth a second buffer): learner -> actor the weights of
the next rollout; actor -> learner the rollout's transitions with GAE already taken, its
finished episodes and a ``snapshot`` of the actor's state at the end of the rollout
(episodes, curriculum, sampling RNG) from which a checkpoint resumes exactly. The actor
ignores Ctrl-C and SIGTERM (the learner's to handle: it finishes its update, writes the
final checkpoint, then ends the actor, which also goes when the pipe closes); the learner
kills it at the end and raises ``ActorDied`` (one line) if it dies first.
"""

from __future__ import annotations

import multiprocessing as mp
import signal
import time
from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np
import torch

from mjcorridor.batch import ARRIVED, FLYING, STATUS_NAMES, CorridorBatch
from mjcorridor.config import EnvConfig
from mjcorridor.scenarios import scenario
from mjcorridor.training.mixture import (
    PADDING,
    MixtureBatch,
    merge_obs,
    mixture_config,
    pad_merge,
    step_groups,
)
from mjcorridor.training.options import Args, flown_config, training_terms, uav_counts
from mjcorridor.training.ppo import Curriculum, compute_gae
from mjcorridor.transrl.model import (
    ModelConfig,
    TransRLNet,
    obs_to_tensors,
    sample_actions,
)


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
    safety: np.ndarray = field(default_factory=lambda: np.zeros(len(SAFETY_COUNTS), np.int64))
    """The rollout's SAFETY_COUNTS (all 0 without a safety filter)."""


@dataclass
class Transitions:
    """The active UAV transitions of a rollout, flat (M, ...) float32 (mask bool): what a PPO
    update reads. logp is the behaviour policy's (the weights that collected the rollout);
    adv and ret are GAE advantages and returns, or None with ``steps`` set (the actor's
    rollouts): the learner takes them with its own values (``with_values``)."""

    own: np.ndarray
    tokens: np.ndarray
    mask: np.ndarray
    actions: np.ndarray
    logp: np.ndarray
    adv: np.ndarray | None
    ret: np.ndarray | None
    episodes: list[dict] = field(default_factory=list)
    counts: np.ndarray | None = None
    """Each transition's number of neighbours, if its tokens are compacted (real ones
    first): what the fast network's grouped minibatches need."""
    steps: dict[str, np.ndarray] | None = None
    """The (T, W, N) arrays GAE needs but the values: rewards, active, terminated,
    truncated, final_values, next_values."""
    safety: np.ndarray | None = None
    """The rollout's SAFETY_COUNTS."""

    def __len__(self) -> int:
        return len(self.logp)

    def with_values(self, values: np.ndarray, gamma: float, lam: float) -> Transitions:
        """A copy with adv and ret from GAE over `values` (M,) of these transitions (the
        bootstrap values of truncations and of the rollout's end stay the actor's)."""
        s = self.steps
        idx = np.flatnonzero(s["active"].reshape(-1))
        full = np.zeros(s["active"].shape, np.float32)
        full.reshape(-1)[idx] = values
        adv, ret = compute_gae(s["rewards"], full, s["active"], s["terminated"],
                               s["truncated"], s["final_values"], s["next_values"], gamma, lam)
        return replace(self, adv=adv.reshape(-1)[idx], ret=ret.reshape(-1)[idx])

    def share(self, rows: np.ndarray) -> tuple[np.ndarray, list[int] | None]:
        """The rows of one minibatch sorted by neighbour count, and its groups (how many
        rows have 0, 1, ... neighbours) for the fast network; as they are, with None, if
        the tokens are not compacted."""
        if self.counts is None:
            return rows, None
        rows = rows[np.argsort(self.counts[rows], kind="stable")]
        return rows, np.bincount(self.counts[rows], minlength=self.mask.shape[1] + 1).tolist()

    def group(self, order: np.ndarray, size: int) -> list[list[int]] | None:
        """Sort the rows of each minibatch (order[start:start + size]) by neighbour count,
        in place, and return each one's groups for the fast network; None if the tokens
        are not compacted."""
        if self.counts is None:
            return None
        groups = []
        for start in range(0, len(order), size):
            order[start:start + size], share = self.share(order[start:start + size])
            groups.append(share)
        return groups


SAFETY_COUNTS = ("uav_steps", "changed", "infeasible")
"""What a rollout counts of the safety filter: the UAV-steps flown, those whose action the
filter changed and those it found infeasible (progress.csv: their rates per update)."""


def intervention_penalty(info: dict, weight: float, a_max: float) -> np.ndarray:
    """The trainer's reward term "intervention" of a step, (B, N): -weight x
    |a_flown - a_policy| / a_max (info["safety"]["correction"], in acceleration units) for
    each UAV that flew it, 0 for the others."""
    return -weight * info["safety"]["correction"] / a_max * info["active"]


def safety_counts(info: dict) -> np.ndarray:
    """A step's SAFETY_COUNTS (over the UAVs that flew it)."""
    active = info["active"]
    return np.array([active.sum(), (info["safety"]["changed"] & active).sum(),
                     (info["safety"]["infeasible"] & active).sum()], np.int64)


def transitions(buf: Rollout, gamma: float, lam: float, compact: bool = False,
                gae: bool = True) -> Transitions:
    """The rollout's active transitions, flattened, with GAE over the rollout (gae=False:
    without, keeping what GAE needs in ``steps``). compact: each transition's real
    neighbour tokens moved to the first columns, and their counts kept."""
    idx = np.flatnonzero(buf.active.reshape(-1))

    def flat(x: np.ndarray, dtype=np.float32) -> np.ndarray:
        return x.reshape(-1, *x.shape[3:])[idx].astype(dtype, copy=False)

    data = Transitions(own=flat(buf.obs["self"]), tokens=flat(buf.obs["neighbors"]),
                       mask=flat(buf.obs["mask"], bool), actions=flat(buf.actions),
                       logp=flat(buf.logp), adv=None, ret=None, episodes=buf.episodes,
                       safety=buf.safety)
    if gae:
        adv, ret = compute_gae(buf.rewards, buf.values, buf.active, buf.terminated,
                               buf.truncated, buf.final_values, buf.next_values, gamma, lam)
        data.adv, data.ret = flat(adv), flat(ret)
    else:
        data.steps = {k: getattr(buf, k) for k in ("rewards", "active", "terminated",
                                                   "truncated", "final_values", "next_values")}
    if compact:
        first = np.argsort(~data.mask, axis=1, kind="stable")
        data.tokens = np.take_along_axis(data.tokens, first[..., None], axis=1)
        data.mask = np.take_along_axis(data.mask, first, axis=1)
        data.counts = data.mask.sum(1)
    return data


PART_SEED = 100_003
"""A data-parallel rank r seeds its worlds seed + PART_SEED * r (rank 0: the run's seed)."""


def training_route(args: Args) -> tuple[str | int, bool | None]:
    """The route spec and test flag the trainer draws episodes from: the scenario's, or
    random routes of --corridors corridors (training mode)."""
    if args.scenario is None:
        return args.corridors, None
    preset = scenario(args.scenario)
    return preset.route, preset.test


class MixedBatch:
    """Worlds of different UAV counts as one auto-resetting batch of num_worlds x
    max(counts) slots, with CorridorBatch's interface as the Collector uses it: one
    CorridorBatch per run of equal counts (group g seeded seed + g), side by side. A world's
    slots past its count are padding: status PADDING, never active, zero observation rows
    (mask 0), rewards and terminations."""

    def __init__(self, counts: list[int], seed: int, **kwargs):
        starts = [0] + [w for w in range(1, len(counts)) if counts[w] != counts[w - 1]]
        sizes = np.diff([*starts, len(counts)])
        self.batches = [CorridorBatch(num_worlds=int(size), num_uavs=counts[start],
                                      seed=seed + g, auto_reset=True, **kwargs)
                        for g, (start, size) in enumerate(zip(starts, sizes, strict=True))]
        self.num_worlds, self.num_uavs = len(counts), max(counts)
        self.config = self.batches[0].config

    @property
    def status(self) -> np.ndarray:
        return pad_merge([b.status for b in self.batches], self.num_uavs, PADDING)

    @property
    def difficulty(self) -> float:
        return self.batches[0].difficulty

    @difficulty.setter
    def difficulty(self, value: float) -> None:
        for b in self.batches:
            b.difficulty = value

    def reset(self, seed: int | None = None) -> tuple[dict[str, np.ndarray], dict]:
        """Reset every world (seed: group g reseeded with seed + g)."""
        obs = [b.reset(seed=None if seed is None else seed + g)[0]
               for g, b in enumerate(self.batches)]
        return merge_obs(obs, self.num_uavs), {"status": self.status}

    def observation(self) -> dict[str, np.ndarray]:
        return merge_obs([b.observation() for b in self.batches], self.num_uavs)

    def step(self, actions: np.ndarray):
        """CorridorBatch.step over all groups (``mixture.step_groups``)."""
        return step_groups(self.batches, actions, self.num_uavs)

    def state_dict(self) -> dict:
        return {"groups": [b.state_dict() for b in self.batches]}

    def load_state_dict(self, state: dict) -> None:
        if len(state.get("groups", ())) != len(self.batches):
            raise ValueError(f"saved mixed batch has {len(state.get('groups', ()))} groups, "
                             f"this one {len(self.batches)} (a different --uav-mix?)")
        for b, s in zip(self.batches, state["groups"], strict=True):
            b.load_state_dict(s)


class Collector:
    """The batch of worlds, each UAV's episode so far and the curriculum; ``collect`` flies
    one rollout with ``net`` (sampling with torch's global RNG). With --uav-mix the worlds
    have different UAV counts (a MixedBatch: padded slots never fly, so they give no
    transitions and no GAE terms).

    part = (rank, ranks): this collector flies worlds rank, rank + ranks, ... of the run's
    (the data-parallel trainer's share), its batch seeded seed + PART_SEED * rank; with more
    than one rank the curriculum is not moved within a rollout: ``advance`` moves it after
    one, from the finished episodes of every rank.

    With --mixture the batch is a MixtureBatch (training/mixture.py): each rollout may begin
    with new families (then every world restarts, and the per-world UAV counts and stream
    flags change)."""

    def __init__(self, args: Args, env_config: EnvConfig, net: TransRLNet,
                 device: torch.device, part: tuple[int, int] = (0, 1)):
        self.args, self.net, self.device = args, net, device
        env_config = flown_config(args, env_config)   # every scheme collects here
        self.terms, self.a_max = training_terms(args), env_config.limits.a_max
        self.curriculum = Curriculum(args.zeta_start, args.zeta_step, args.promote_rate,
                                     args.promote_window)
        self.live_curriculum = part[1] == 1
        counts = uav_counts(args)[part[0]::part[1]]
        if not counts:
            raise ValueError(f"--num-worlds {args.num_worlds} leaves no world to collector "
                             f"{part[0]} of {part[1]}")
        self.uavs = np.array(counts)  # each world's UAV count
        self.num_worlds = len(counts)
        seed = args.seed + PART_SEED * part[0]
        route, test = training_route(args)
        common = {"route": route, "mode": args.mode, "config": env_config, "test": test,
                  "difficulty": self.curriculum.zeta, "backend": args.backend}
        if args.mixture:
            self.batch = MixtureBatch(mixture_config(args), self.num_worlds, seed,
                                      replace(env_config, backend=args.backend),
                                      self.curriculum.zeta)
        elif len(set(counts)) == 1:
            self.batch = CorridorBatch(num_worlds=self.num_worlds, num_uavs=counts[0],
                                       seed=seed, auto_reset=True, **common)
        else:
            self.batch = MixedBatch(counts, seed, **common)
        self._restart()

    def _restart(self) -> None:
        """Every world from a reset: the episodes' bookkeeping afresh, each world's UAV
        count and whether its flights are a continuous stream."""
        self.obs, _ = self.batch.reset()
        if isinstance(self.batch, MixtureBatch):
            self.uavs, self.streams = self.batch.counts, self.batch.streams
        else:
            self.streams = np.full(self.num_worlds, self.batch.config.traffic.continuous)
        shape = (self.num_worlds, self.batch.num_uavs)
        self.ep_return, self.ep_discount = np.zeros(shape), np.ones(shape)
        self.ep_terms = np.zeros((*shape, len(self.terms)))
        self.world_zeta = np.full(self.num_worlds, self.curriculum.zeta)

    def advance(self, episodes: list[dict]) -> None:
        """Feed the curriculum the finished episodes drawn at its level (in order) and fly
        the next ones at its zeta: after a rollout, with more than one rank."""
        self.curriculum.record(np.array([e["arrival"] for e in episodes
                                         if e["zeta"] == self.curriculum.zeta]))
        self.set_zeta(self.curriculum.zeta)

    def set_zeta(self, zeta: float) -> None:
        """Episodes from now on are drawn at zeta (a partner rank: the learner's level)."""
        self.curriculum.zeta = zeta
        self.batch.difficulty = zeta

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
        if isinstance(self.batch, MixtureBatch):
            self.batch.difficulty = self.curriculum.zeta     # the next families' level
            if self.batch.begin_rollout():
                self._restart()
        a, t, n = self.args, self.args.rollout_steps, self.batch.num_uavs
        buf = Rollout(obs={k: np.zeros((t, *v.shape), v.dtype) for k, v in self.obs.items()},
                      **{name: np.zeros((t, self.num_worlds, n), dtype)
                         for name, dtype in (("logp", np.float32), ("values", np.float32),
                                             ("rewards", np.float32), ("active", bool),
                                             ("terminated", bool), ("truncated", bool),
                                             ("final_values", np.float32))},
                      actions=np.zeros((t, self.num_worlds, n, 3)))
        for step in range(t):
            for k, v in self.obs.items():
                buf.obs[k][step] = v
            buf.actions[step], buf.logp[step], buf.values[step] = self._policy(self.obs)
            # the batch flies the safety filter's action (config.safety); the rollout keeps
            # the policy's own and its log-probability, which PPO learns from
            self.obs, rewards, term, trunc, info = self.batch.step(buf.actions[step])
            if "safety" in info:
                penalty = intervention_penalty(info, a.safety_penalty, self.a_max)
                rewards = rewards + penalty
                info = {**info, "reward_terms": {**info["reward_terms"],
                                                 "intervention": penalty}}
                buf.safety += safety_counts(info)
            buf.rewards[step] = rewards * a.reward_scale
            buf.active[step], buf.terminated[step], buf.truncated[step] = (
                info["active"], term, trunc)
            if trunc.any():  # truncated UAVs end their world: V of its final observation
                done = np.flatnonzero(info["done_worlds"])
                buf.final_values[step, done] = np.where(
                    trunc[done], self._value(info["final_observation"]), 0.0)
            self._track(rewards, info, buf.episodes)
        buf.next_values = self._value(self.obs)
        return buf

    def _track(self, rewards: np.ndarray, info: dict, episodes: list[dict]) -> None:
        """Per-UAV discounted returns and reward terms; the flights of continuous streams
        (``_track_flights``) and the finished worlds of the others feed the statistics and
        the curriculum (a world's statistics are over its own UAVs, not its padding slots)."""
        active = info["active"]
        self.ep_return += self.ep_discount * rewards * active
        self.ep_discount = np.where(active, self.ep_discount * self.args.gamma, self.ep_discount)
        self.ep_terms += np.stack([info["reward_terms"][k] for k in self.terms], axis=-1)
        if self.streams.any():
            self._track_flights(info["flights"], episodes)
        done = np.flatnonzero(info["done_worlds"])
        ended = np.flatnonzero(~self.streams[done])        # rows of final_status, and worlds
        if len(ended):
            self._track_worlds(done[ended], info["final_status"][ended], episodes)
        self.world_zeta[done] = self.batch.difficulty
        if len(ended) or self.streams.any():     # the worlds reset next take the current zeta
            self.batch.difficulty = self.curriculum.zeta

    def _track_worlds(self, done: np.ndarray, status: np.ndarray, episodes: list[dict]
                      ) -> None:
        """The episodes of the worlds `done` (status: their final (D, N) statuses)."""
        arrival = np.array([np.mean(status[j, :self.uavs[w]] == ARRIVED)
                            for j, w in enumerate(done)])
        for j, w in enumerate(done):
            n = self.uavs[w]
            episodes.append({"zeta": self.world_zeta[w], "return": self.ep_return[w, :n].mean(),
                             "arrival": float(arrival[j]),
                             "status": np.bincount(status[j, :n], minlength=len(STATUS_NAMES)),
                             "terms": self.ep_terms[w, :n].mean(axis=0)})
        if self.live_curriculum:
            self.curriculum.record(arrival[self.world_zeta[done] == self.curriculum.zeta])
        self.ep_return[done], self.ep_discount[done], self.ep_terms[done] = 0.0, 1.0, 0.0

    def _track_flights(self, flights, episodes: list[dict]) -> None:
        """Continuous flow: every flight that flew and ended before its world's horizon is an
        episode of the statistics and of the curriculum (its slot's discounted return and
        reward terms since it departed; a flight cut by the horizon is in neither, its end
        is not its own); a slot's sums restart with each flight. Worlds reset at their
        horizon take the current zeta."""
        flew = flights.departed
        w, i, outcome = flights.world[flew], flights.slot[flew], flights.outcome[flew]
        own = ~flights.censored[flew]
        arrival, zeta = (outcome == ARRIVED).astype(float), self.world_zeta[w]
        status = np.eye(len(STATUS_NAMES), dtype=np.int64)[outcome]
        episodes.extend({"zeta": z, "return": r, "arrival": x, "status": c, "terms": t}
                        for z, r, x, c, t in zip(zeta[own], self.ep_return[w, i][own],
                                                 arrival[own], status[own],
                                                 self.ep_terms[w, i][own], strict=True))
        if self.live_curriculum:
            self.curriculum.record(arrival[own & (zeta == self.curriculum.zeta)])
        self.ep_return[w, i], self.ep_discount[w, i], self.ep_terms[w, i] = 0.0, 1.0, 0.0

    def snapshot(self) -> dict:
        """What a checkpoint keeps of the collection: the episodes ("env": batch state and
        returns, None in physics mode, whose MuJoCo state is not saved), the curriculum and
        torch's RNG (it samples the actions). Arrays are copies."""
        env = None
        if self.args.mode == "kinematic":
            env = {"batch": self.batch.state_dict(), "ep_return": self.ep_return.copy(),
                   "ep_discount": self.ep_discount.copy(), "ep_terms": self.ep_terms.copy(),
                   "world_zeta": self.world_zeta.copy()}
        return {"env": env, "curriculum": self.curriculum.state(),
                "torch": torch.get_rng_state()}

    def load(self, snapshot: dict, reset_seed: int | None = None) -> None:
        """Continue from a snapshot. Without its "env" the episodes restart, reset with
        reset_seed (with None they go on as they are: a new run's)."""
        self.curriculum.load(snapshot["curriculum"])
        torch.set_rng_state(snapshot["torch"])
        env = snapshot["env"]
        if env is None:
            self.batch.difficulty = self.curriculum.zeta
            if reset_seed is not None:
                self.world_zeta[:] = self.curriculum.zeta
                self.obs, _ = self.batch.reset(seed=reset_seed)
            return
        self.batch.load_state_dict(env["batch"])
        self.obs = self.batch.observation()
        self.ep_return, self.ep_discount = env["ep_return"].copy(), env["ep_discount"].copy()
        self.ep_terms, self.world_zeta = env["ep_terms"].copy(), env["world_zeta"].copy()


# ---------------------------------------------------------------------- the actor process
class ActorDied(RuntimeError):
    """The actor process ended or failed before the run did (the message is one line)."""


def cpu_weights(net: torch.nn.Module) -> dict[str, torch.Tensor]:
    """A CPU copy of the network's state dict (what the actor is sent)."""
    return {k: v.detach().to("cpu", copy=True) for k, v in net.state_dict().items()}


def _to_pipe(snapshot: dict) -> dict:
    """The snapshot with its torch RNG state as a numpy array: only plain pickles go through
    the pipe (torch passes tensors as shared-memory file descriptors, which fail once one
    side has gone). Weights go as numpy arrays too."""
    return {**snapshot, "torch": snapshot["torch"].numpy()}


def _from_pipe(snapshot: dict) -> dict:
    return {**snapshot, "torch": torch.from_numpy(snapshot["torch"])}


STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
"""What a worker ignores: a Ctrl-C or a SIGTERM sent to the whole process group is the
learner's, which stops after its update and needs the worker for it."""


def ignore_stop_signals() -> None:
    for signum in STOP_SIGNALS:
        signal.signal(signum, signal.SIG_IGN)


class Worker:
    """A process the trainer spawns (torch threads 1, Ctrl-C and SIGTERM ignored, gone when
    the pipe closes) and the one pipe to it: messages are tuples, ("error", line) is how the
    process reports its own failure. ``died`` is raised, in one line, when it is gone; ``close()``
    ends and reaps it (also on errors: use it as a context manager)."""

    name = "worker"
    died: type[RuntimeError] = RuntimeError

    def __init__(self, target, setup: dict):
        ctx = mp.get_context("spawn")  # never fork a process that holds torch's threads
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(target=target, args=(child, setup), daemon=True,
                                   name=f"mjcorridor-{self.name}")
        self.process.start()
        child.close()

    def _send(self, message) -> None:
        try:
            self.conn.send(message)
        except (BrokenPipeError, ConnectionResetError, EOFError):
            raise self.died(self._why()) from None

    def _receive(self):
        while not self.conn.poll(0.2):
            if not self.process.is_alive() and not self.conn.poll(0):  # (its last words?)
                raise self.died(self._why())
        try:
            message = self.conn.recv()
        except (EOFError, ConnectionResetError):
            raise self.died(self._why()) from None
        if message[0] == "error":
            raise self.died(f"the {self.name} process failed: {message[1]}")
        return message

    def _why(self) -> str:
        """Why the process is gone: its own error message if it sent one, else its exit."""
        try:
            if self.conn.poll(0) and (message := self.conn.recv())[0] == "error":
                return f"the {self.name} process failed: {message[1]}"
        except (EOFError, OSError):
            pass
        self.process.join(1.0)
        code = self.process.exitcode
        how = (f"was killed by signal {signal.Signals(-code).name}" if code and code < 0
               else f"exited with status {code}" if code is not None else "stopped answering")
        return f"the {self.name} process (pid {self.process.pid}) {how}"

    def close(self) -> None:
        """End the process (whatever it is doing is not needed any more: it ignores SIGTERM,
        so SIGKILL) and reap it."""
        self.conn.close()
        if self.process.is_alive():
            self.process.kill()
        self.process.join()
        self.process.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class Actor(Worker):
    """The learner's handle on the actor process.

    ``send(weights)`` queues the weights of a coming rollout (the actor collects one rollout
    per weights sent, in order); ``receive()`` waits for the next rollout and returns
    (transitions, snapshot, collect_seconds); ``behaviour`` is the weights of the rollout
    now being collected (what a checkpoint stores to resume exactly).
    """

    name, died = "actor", ActorDied

    def __init__(self, args: Args, env_config: EnvConfig, model_config: ModelConfig,
                 snapshot: dict, reset_seed: int | None, compact: bool):
        super().__init__(_actor_main, {
            "args": args, "env_config": env_config, "model_config": model_config,
            "snapshot": _to_pipe(snapshot), "reset_seed": reset_seed, "fast": True,
            "compact": compact})
        self.sent: deque[dict[str, torch.Tensor]] = deque()

    @property
    def behaviour(self) -> dict[str, torch.Tensor]:
        return self.sent[0]

    def send(self, weights: dict[str, torch.Tensor]) -> None:
        self.sent.append(weights)
        self._send({k: v.numpy() for k, v in weights.items()})

    def receive(self) -> tuple[Transitions, dict, float]:
        message = self._receive()
        self.sent.popleft()
        return message[1], _from_pipe(message[2]), message[3]


def report(conn, err: Exception) -> None:
    """A worker's failure, as its one-line ("error", ...) message (if the pipe still
    stands)."""
    first = str(err).strip().splitlines()[0] if str(err).strip() else ""
    try:
        conn.send(("error", f"{type(err).__name__}: {first}"))
    except OSError:
        pass


def _actor_main(conn, setup: dict) -> None:
    """The actor process: a Collector with a CPU network; one rollout per weights received."""
    ignore_stop_signals()
    torch.set_num_threads(1)
    try:
        args = setup["args"]
        net = TransRLNet(setup["model_config"]).eval()
        net.fast = setup["fast"]
        collector = Collector(args, setup["env_config"], net, torch.device("cpu"))
        collector.load(_from_pipe(setup["snapshot"]), setup["reset_seed"])
        while True:
            weights = conn.recv()
            start = time.perf_counter()
            net.load_state_dict({k: torch.from_numpy(v) for k, v in weights.items()})
            data = transitions(collector.collect(), args.gamma, args.gae_lambda,
                               compact=setup["compact"], gae=False)
            snapshot = _to_pipe(collector.snapshot())
            conn.send(("rollout", data, snapshot, time.perf_counter() - start))
    except (EOFError, BrokenPipeError, ConnectionResetError):
        return  # the learner is gone or closed the pipe: nothing left to do
    except Exception as err:  # noqa: BLE001 - reported to the learner, in one line
        report(conn, err)
