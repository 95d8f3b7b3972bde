"""TorchRL view of CorridorBatch: an ``EnvBase`` batched over worlds (the [torchrl] extra).

    from mjcorridor.torchrl import CorridorTorchRLEnv
    env = CorridorTorchRLEnv(num_worlds=64, num_uavs=5, route=4, seed=0)
    rollout = env.rollout(200, break_when_any_done=False)   # resets done worlds itself

Nothing else in mjcorridor imports this module (or torchrl). The layout follows TorchRL's
multi-agent envs (torchrl.envs.libs.vmas): ``batch_size=[B]``, one group ``"agents"`` of the
N UAVs, every per-UAV entry shaped ``(B, N, ...)``:

- ``("agents", "observation")`` float32 ``(B, N, D)``: the UAV's observation flattened for
  MLPs, D = SELF_DIM + K * token width + K: own state, the K neighbour tokens row by row
  (padding rows are zeros), then the token mask as 0.0 / 1.0 (``flat_observation``);
- ``("agents", "self")`` ``(B, N, SELF_DIM)``, ``("agents", "neighbors")`` ``(B, N, K, F)``,
  ``("agents", "mask")`` bool ``(B, N, K)`` (True = a real token): CorridorBatch's
  observation dict as a set, for models that take one;
- ``("agents", "info", "status")`` int64 ``(B, N)``: codes of mjcorridor.STATUS_NAMES;
  with a safety filter (``config.safety``, applied inside the batch's step) also
  ``("agents", "info", "safety_changed" | "safety_infeasible" | "safety_recovering")``
  bool and ``"safety_correction"`` float32 ``(B, N)``: what the filter did in the step
  (all False / 0 after a reset);
- ``("agents", "action")`` float32 ``(B, N, 3)`` in [0, 1] (rows of UAVs that do not fly
  are ignored);
- ``("agents", "reward")`` float32 ``(B, N, 1)``;
- ``("agents", "done" | "terminated" | "truncated")`` bool ``(B, N, 1)``: the UAV has ended
  (arrived, collided, breached, hit an obstacle: terminated; timed out: truncated), and
  stays so until its world resets. With continuous flow (docs/design.md section 14) they
  are per flight: set in the step whose flight ended (the slot's next flight is already
  queued in ``("next", ...)``), clear again from the next step on;
- ``"done" | "terminated" | "truncated"`` bool ``(B, 1)``: the world has ended (no UAV
  flies or waits); truncated if any of its UAVs timed out, else terminated.

Departure schedules (``config.traffic``): a UAV waiting to depart (status WAITING) is alive
but inactive, as in the PettingZoo env: not done, an all-zero observation (mask all False),
reward 0, its action ignored. So a world is not done while any UAV waits, and a reset never
returns a done world, whatever the schedule.

Auto-reset the TorchRL way: ``step`` never resets. A done world's last observation is in
``("next", ...)`` of the step that ended it; TorchRL (``rollout``, collectors,
``step_and_maybe_reset``) then calls ``reset`` with a ``"_reset"`` mask and only the masked
worlds start a new episode, drawing from the batch's RNG exactly as CorridorBatch's own
``auto_reset`` does at the end of ``step``: for the same seed and actions, the trajectories
equal CorridorBatch's (``auto_reset=True``: its ``final_observation`` is what ``"next"``
holds, its returned observation is the reset one).

Seeding: ``seed=`` at construction, ``env.set_seed(s)`` or ``env.reset(seed=s)``; the next
full reset then equals ``CorridorBatch.reset(s)``.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from .batch import FLYING, SAFETY_INFO, STATUS_NAMES, TIMEOUT, WAITING, CorridorBatch
from .config import EnvConfig
from .observations import SELF_DIM, token_dim

GROUP = "agents"
OBSERVATION_KEYS = ("observation", "self", "neighbors", "mask")
"""The observation entries of the group (besides ``("agents", "info")``)."""


def flat_dim(config: EnvConfig) -> int:
    """D of ``("agents", "observation")``: own state, K tokens and the K mask values."""
    k = config.observation.max_neighbors
    return SELF_DIM + k * token_dim(config.observation) + k


def flat_observation(obs: dict[str, np.ndarray]) -> np.ndarray:
    """CorridorBatch's observation dict (any leading dims) -> float32 ``(..., D)``: own
    state, the neighbour tokens row by row, then the mask as 0.0 / 1.0."""
    own = np.asarray(obs["self"], dtype=np.float32)
    tokens = np.asarray(obs["neighbors"], dtype=np.float32)
    mask = np.asarray(obs["mask"]).astype(np.float32)
    return np.concatenate([own, tokens.reshape(*tokens.shape[:-2], -1), mask], axis=-1)


class CorridorTorchRLEnv(EnvBase):
    """B worlds of N UAVs (a CorridorBatch) as a TorchRL env with ``batch_size=[B]``.

    The batch arguments (route, mode, config, test, difficulty, scene, scenario, seed) are
    CorridorBatch's; ``env.batch`` is the batch, with its read-only state. device: where
    the tensors are put (the simulation runs on the CPU). clamp_actions: clip actions to
    [0, 1] first (else a flying UAV's action outside [0, 1] raises ValueError, as in
    CorridorBatch).
    """

    batch_locked = True

    def __init__(self, num_worlds: int = 1, num_uavs: int = 5, route=None,
                 mode: str = "kinematic", *, seed: int | None = None,
                 config: EnvConfig | None = None, test: bool | None = None,
                 difficulty: float = 1.0, scene=None, scenario: str | None = None,
                 device: torch.device | str = "cpu", clamp_actions: bool = False):
        if not isinstance(clamp_actions, bool):
            raise TypeError(f"clamp_actions must be True or False, got {clamp_actions!r}")
        try:
            device = torch.device(device)
        except (RuntimeError, TypeError):
            raise ValueError(f"device must be a torch.device or a device name such as 'cpu' "
                             f"or 'cuda:0', got {device!r}") from None
        self.batch = CorridorBatch(num_worlds, num_uavs, route, mode, seed, config, test,
                                   difficulty, auto_reset=False, scene=scene,
                                   scenario=scenario)
        super().__init__(device=device, batch_size=torch.Size([self.batch.num_worlds]))
        self.clamp_actions = clamp_actions
        self.num_worlds, self.num_uavs = self.batch.num_worlds, self.batch.num_uavs
        self.group_map = {GROUP: [f"uav_{i}" for i in range(self.num_uavs)]}
        self._pending_seed: int | None = None
        self._make_specs()

    @property
    def n_agents(self) -> int:
        return self.num_uavs

    @property
    def config(self) -> EnvConfig:
        return self.batch.config

    def _make_specs(self) -> None:
        b, n = self.num_worlds, self.num_uavs
        k = self.config.observation.max_neighbors
        f = token_dim(self.config.observation)
        dev = self.device

        def float_spec(*shape: int) -> Unbounded:
            return Unbounded(shape=(b, n, *shape), dtype=torch.float32, device=dev)

        def flags(*shape: int) -> Categorical:
            return Categorical(n=2, shape=shape, dtype=torch.bool, device=dev)

        safety = {} if self.config.safety.mode == "none" else {
            f"safety_{k}": (Unbounded(shape=(b, n), dtype=torch.float32, device=dev)
                            if k == "correction" else flags(b, n)) for k in SAFETY_INFO}
        info = Composite(status=Categorical(n=len(STATUS_NAMES), shape=(b, n),
                                            dtype=torch.int64, device=dev),
                         **safety, shape=(b, n), device=dev)
        group_obs = Composite({
            "observation": float_spec(flat_dim(self.config)), "self": float_spec(SELF_DIM),
            "neighbors": float_spec(k, f),
            "mask": Binary(n=k, shape=(b, n, k), dtype=torch.bool, device=dev),
            "info": info}, shape=(b, n), device=dev)
        self.full_observation_spec = Composite({GROUP: group_obs}, shape=(b,), device=dev)
        self.full_action_spec = Composite(
            {GROUP: Composite(action=Bounded(0.0, 1.0, shape=(b, n, 3), dtype=torch.float32,
                                             device=dev), shape=(b, n), device=dev)},
            shape=(b,), device=dev)
        self.full_reward_spec = Composite(
            {GROUP: Composite(reward=float_spec(1), shape=(b, n), device=dev)},
            shape=(b,), device=dev)
        self.full_done_spec = Composite(
            done=flags(b, 1), terminated=flags(b, 1), truncated=flags(b, 1),
            **{GROUP: Composite(done=flags(b, n, 1), terminated=flags(b, n, 1),
                                truncated=flags(b, n, 1), shape=(b, n), device=dev)},
            shape=(b,), device=dev)

    # ------------------------------------------------------------------ TorchRL hooks
    def _set_seed(self, seed: int | None) -> None:
        self._pending_seed = _checked_seed(seed, "set_seed")

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        seed = _checked_seed(kwargs.pop("seed", None), "reset")
        if seed is None:
            seed = self._pending_seed
        worlds = self._worlds_to_reset(tensordict)
        if worlds is None:
            self.batch.reset(seed)
            self._pending_seed = None
        elif len(worlds):
            self.batch.reset(seed, worlds=worlds)
            self._pending_seed = None
        return self._output(self.batch.observation())

    def _worlds_to_reset(self, tensordict: TensorDictBase | None) -> np.ndarray | None:
        """Indices of the worlds a "_reset" mask asks for (None: all of them)."""
        if tensordict is None:
            return None
        keys = tensordict.keys(True)
        if "_reset" in keys:
            mask = tensordict.get("_reset")
            if mask.numel() != self.num_worlds:
                raise ValueError(f"_reset must have shape ({self.num_worlds}, 1), one flag per "
                                 f"world, got {tuple(mask.shape)}")
            mask = mask.reshape(self.num_worlds)
        elif (GROUP, "_reset") in keys:      # a world resets once all its UAVs do
            mask = tensordict.get((GROUP, "_reset"))
            if mask.numel() != self.num_worlds * self.num_uavs:
                raise ValueError(f"('{GROUP}', '_reset') must have shape ({self.num_worlds}, "
                                 f"{self.num_uavs}, 1), one flag per UAV, got "
                                 f"{tuple(mask.shape)}")
            mask = mask.reshape(self.num_worlds, -1).all(-1)
        else:
            return None
        mask = mask.cpu().numpy()
        return None if mask.all() else np.flatnonzero(mask)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get((GROUP, "action"), None)
        if action is None:
            raise ValueError(f"the tensordict has no ('{GROUP}', 'action'): put the "
                             f"({self.num_worlds}, {self.num_uavs}, 3) actions there")
        action = action.detach().to("cpu", torch.float64).numpy()
        if self.clamp_actions:
            action = np.clip(action, 0.0, 1.0)
        obs, rewards, terminated, truncated, info = self.batch.step(action)
        return self._output(obs, rewards, terminated, truncated, info.get("safety"))

    # ------------------------------------------------------------------ building outputs
    def _tensor(self, array: np.ndarray, dtype: torch.dtype | None = None) -> torch.Tensor:
        array = np.ascontiguousarray(array)
        if not array.flags.writeable:                       # the batch's read-only views
            array = array.copy()
        t = torch.from_numpy(array)
        return t.to(device=self.device, dtype=dtype or t.dtype)

    def _safety(self, safety: dict[str, np.ndarray] | None) -> dict[str, torch.Tensor]:
        """The info entries of the safety filter (none without one; zeros after a reset)."""
        if self.config.safety.mode == "none":
            return {}
        shape = (self.num_worlds, self.num_uavs)
        return {f"safety_{k}": self._tensor(
            safety[k] if safety is not None else np.zeros(shape, bool if k != "correction"
                                                           else np.float32),
            torch.float32 if k == "correction" else torch.bool) for k in SAFETY_INFO}

    def _output(self, obs: dict[str, np.ndarray], rewards: np.ndarray | None = None,
                terminated: np.ndarray | None = None,
                truncated: np.ndarray | None = None,
                safety: dict[str, np.ndarray] | None = None) -> TensorDictBase:
        """The tensordict of a reset (no rewards) or of a step (with the step's rewards and
        its per-flight terminations and truncations (B, N), which with continuous flow are
        the only trace of a flight that ended: its slot is already queued again)."""
        b, n = self.num_worlds, self.num_uavs
        status = self.batch.status
        live = (status == FLYING) | (status == WAITING)
        timeout = status == TIMEOUT
        world_done = ~live.any(axis=1, keepdims=True)
        world_truncated = world_done & timeout.any(axis=1, keepdims=True)
        term, trunc = ~live & ~timeout, timeout
        if terminated is not None:
            term, trunc = term | terminated, trunc | truncated
        group = {
            "observation": self._tensor(flat_observation(obs)),
            "self": self._tensor(obs["self"]),
            "neighbors": self._tensor(obs["neighbors"]),
            "mask": self._tensor(obs["mask"] != 0),
            "info": TensorDict(status=self._tensor(status, torch.int64), **self._safety(safety),
                               batch_size=(b, n), device=self.device),
            "done": self._tensor((term | trunc)[..., None]),
            "terminated": self._tensor(term[..., None]),
            "truncated": self._tensor(trunc[..., None]),
        }
        if rewards is not None:
            group["reward"] = self._tensor(rewards[..., None], torch.float32)
        return TensorDict({
            GROUP: TensorDict(group, batch_size=(b, n), device=self.device),
            "done": self._tensor(world_done),
            "terminated": self._tensor(world_done & ~world_truncated),
            "truncated": self._tensor(world_truncated),
        }, batch_size=(b,), device=self.device)

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(num_worlds={self.num_worlds}, "
                f"num_uavs={self.num_uavs}, mode={self.batch.mode!r}, device={self.device})")


def _checked_seed(seed, caller: str) -> int | None:
    """`seed` if None or a non-negative integer (TorchRL derives further seeds from it as
    integers), else a one-line ValueError naming `caller`."""
    if seed is None or (isinstance(seed, int | np.integer) and not isinstance(seed, bool)
                        and seed >= 0):
        return seed
    raise ValueError(f"CorridorTorchRLEnv.{caller}: seed must be a non-negative integer or "
                     f"None, got {seed!r}")


def make_env(**kwargs) -> CorridorTorchRLEnv:
    """Build a CorridorTorchRLEnv; see its signature for the arguments."""
    return CorridorTorchRLEnv(**kwargs)
