"""BenchMARL on mjcorridor: the tasks ``mjcorridor/<name>``, a Hydra entry point, and an
adapter that flies a trained BenchMARL policy as a mjcorridor Policy (the [torchrl] extra).

    python -m train.benchmarl algorithm=mappo task=mjcorridor/cttc
    python -m train.benchmarl algorithm=ippo task=mjcorridor/random4 time_limit=20 \\
        export=assets/policies/benchmarl-ippo-random4.pt
    python -m train.benchmarl --help                  # every option (Hydra)
    python -m train.benchmarl fig6 MAPPO=assets/policies/benchmarl-mappo-random4.pt \\
        --episodes 500 --out out/benchmarl_fig6        # the paper's Fig. 6 protocol
    python -m train.benchmarl export RUN/checkpoints/checkpoint_72000.pt policy.pt \\
        --trust-pickle                                 # a checkpoint as a policy file

Any BenchMARL algorithm (continuous actions: mappo, ippo, masac, isac, maddpg, iddpg) and
model (``model=layers/mlp``, ``model=layers/deepsets`` with ``task.observation=set``) runs;
BenchMARL's own defaults (benchmarl/conf) apply, with csv logs only (no wandb) under
runs/benchmarl/. Tasks (YAML in mjcorridor/training/benchmarl_conf/task/mjcorridor/):

    cttc             route cttc (training-mode lengths), 5 UAVs
    random4          random 4-corridor routes, 5 UAVs
    htransrl_train   scenario htransrl-train (random 5-corridor routes, 7 obstacles), 9 UAVs
    htransrl_l20     scenario htransrl-l20 (cttcttc, test mode, obstacles), 12 UAVs
    htransrl_l21     scenario htransrl-l21 (cttcttcttc, test mode, obstacles), 12 UAVs

The env is mjcorridor.torchrl.CorridorTorchRLEnv (batched over worlds, so BenchMARL runs it
as one vectorised env). ``task.observation=flat`` (default) gives each UAV's observation as
one vector (own state, padded tokens, mask: ``("agents", "observation")``) for MLPs;
``set`` gives ``("agents", "self")`` and the tokens as a set ``("agents", "tokens")`` (each
token with its mask bit appended) for set models such as Deepsets.

Options of this entry point (besides BenchMARL's): ``time_limit`` (minutes, default 30;
the run stops after the iteration that passes it, writing a checkpoint; ``time_limit=null``
runs all of ``experiment.max_n_frames``: BenchMARL's default is about 6.5 hours on 2 cores),
``export`` (write the trained
policy to this small file at the end; ``load_policy`` reads it), ``threads`` (torch threads,
default 1).

An exported policy file is weights-only (tensors and plain values: the configs by name,
torch.nn classes by name), so loading one runs nothing. BenchMARL's own checkpoints (their
configs pickled in the run folder, config.pkl) and files exported before (format v1) need
pickles, which can run any code when loaded: they load only with ``trust_pickle=True``
(``--trust-pickle``), and ``export`` converts one into a policy file once.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import tempfile
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torchrl.collectors

if not hasattr(torchrl.collectors, "SyncDataCollector"):
    # BenchMARL 1.5.1 imports SyncDataCollector, which torchrl 0.15 renamed to Collector
    # (same arguments); the alias lets it run on the torchrl that supports torch 2.13.
    torchrl.collectors.SyncDataCollector = torchrl.collectors.Collector

import benchmarl.algorithms  # noqa: E402
import benchmarl.algorithms.ippo  # noqa: E402
import benchmarl.algorithms.mappo  # noqa: E402
import benchmarl.environments  # noqa: E402
import benchmarl.models  # noqa: E402
from benchmarl.environments.common import Task, TaskClass  # noqa: E402
from benchmarl.experiment import Callback, Experiment, ExperimentConfig  # noqa: E402
from benchmarl.utils import _read_yaml_config  # noqa: E402
from tensordict import TensorDict  # noqa: E402
from torchrl.data import Composite, Unbounded  # noqa: E402
from torchrl.envs import EnvBase, Transform  # noqa: E402
from torchrl.envs.utils import ExplorationType, set_exploration_type  # noqa: E402
from torchrl.objectives import ClipPPOLoss  # noqa: E402

from mjcorridor import cli  # noqa: E402
from mjcorridor.batch import ARRIVED  # noqa: E402
from mjcorridor.config import EnvConfig  # noqa: E402
from mjcorridor.torchrl import GROUP, CorridorTorchRLEnv, flat_observation  # noqa: E402
from mjcorridor.transrl.checkpoint import (  # noqa: E402
    NotACheckpoint,
    PickledObjects,
    read_weights_only,
    save_checkpoint,
)


class _ClipPPOLoss(ClipPPOLoss):
    """BenchMARL 1.5.1 passes entropy_coef / critic_coef, which torchrl 0.11 renamed to
    entropy_coeff / critic_coeff (BenchMARL 1.5.2 has the new names but pins torchrl < 0.12,
    which predates torch 2.13)."""

    def __init__(self, *args, **kwargs):
        for old in ("entropy_coef", "critic_coef"):
            if old in kwargs:
                kwargs[old + "f"] = kwargs.pop(old)
        super().__init__(*args, **kwargs)


for _module in (benchmarl.algorithms.mappo, benchmarl.algorithms.ippo):
    if _module.ClipPPOLoss is ClipPPOLoss:
        _module.ClipPPOLoss = _ClipPPOLoss

CONF = Path(__file__).with_name("benchmarl_conf")
ENV_NAME = "mjcorridor"
OBSERVATIONS = ("flat", "set")
EXPORT_FORMAT = "mjcorridor-benchmarl-policy-v2"
"""The marker of an exported policy file (v1, a pickle of BenchMARL's config objects, is
read only with trust_pickle)."""
PICKLED_FORMAT = "mjcorridor-benchmarl-policy-v1"


@dataclass
class TaskConfig:
    """A mjcorridor task. route: letters, or digits for random routes of that many
    corridors (null with a scenario). scenario: a mjcorridor scenario name (sets the route,
    the env config and test mode). test: test-mode routes. max_steps: BenchMARL's evaluation
    rollout length (null: the env's t_max). observation: flat (MLPs) or set."""

    route: str | None = "cttc"
    scenario: str | None = None
    num_uavs: int = 5
    mode: str = "kinematic"
    test: bool = False
    difficulty: float = 1.0
    observation: str = "flat"
    max_steps: int | None = None

    def __post_init__(self) -> None:
        if self.observation not in OBSERVATIONS:
            raise ValueError(f"task.observation must be one of {OBSERVATIONS}, "
                             f"got {self.observation!r}")
        if (self.route is None) == (self.scenario is None):
            raise ValueError("give the task a route or a scenario (the other null)")

    def env_kwargs(self) -> dict[str, Any]:
        if self.scenario is not None:
            return {"scenario": self.scenario}
        route = int(self.route) if str(self.route).isdigit() else self.route
        return {"route": route, "test": self.test}


class TokensWithMask(Transform):
    """Adds ``("agents", "tokens")``: the neighbour tokens with their mask bit as a last
    column, (..., K, F + 1) float32, the set a Deepsets model reads."""

    def __init__(self):
        super().__init__(in_keys=[(GROUP, "neighbors"), (GROUP, "mask")],
                         out_keys=[(GROUP, "tokens")])

    def _call(self, next_tensordict):
        tokens = next_tensordict.get((GROUP, "neighbors"))
        mask = next_tensordict.get((GROUP, "mask")).to(tokens.dtype)
        return next_tensordict.set((GROUP, "tokens"), torch.cat([tokens, mask[..., None]], -1))

    def _reset(self, tensordict, tensordict_reset):
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        spec = observation_spec[GROUP, "neighbors"]
        shape = (*spec.shape[:-1], spec.shape[-1] + 1)
        observation_spec[GROUP, "tokens"] = Unbounded(shape=shape, dtype=spec.dtype,
                                                      device=spec.device)
        return observation_spec


def _base(env: EnvBase) -> CorridorTorchRLEnv:
    """The CorridorTorchRLEnv under BenchMARL's transforms."""
    return getattr(env, "base_env", env)


class MjCorridorClass(TaskClass):
    """BenchMARL's view of a mjcorridor task (benchmarl/environments/common.py)."""

    @property
    def task_config(self) -> TaskConfig:
        return TaskConfig(**self.config)

    def get_env_fun(self, num_envs: int, continuous_actions: bool, seed: int | None,
                    device) -> callable:
        cfg = self.task_config
        kwargs = dict(num_worlds=num_envs, num_uavs=cfg.num_uavs, mode=cfg.mode, seed=seed,
                      difficulty=cfg.difficulty, device=device, clamp_actions=True,
                      **cfg.env_kwargs())
        return lambda: CorridorTorchRLEnv(**kwargs)

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def max_steps(self, env: EnvBase) -> int:
        return self.task_config.max_steps or _base(env).config.limits.t_max

    def has_render(self, env: EnvBase) -> bool:
        return False

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return dict(_base(env).group_map)

    def observation_keys(self) -> tuple[str, ...]:
        return ("observation",) if self.task_config.observation == "flat" else (
            "self", "tokens")

    def observation_spec(self, env: EnvBase) -> Composite:
        spec = env.full_observation_spec_unbatched.clone()
        group = spec[GROUP]
        for key in list(group.keys()):
            if key not in self.observation_keys():
                del group[key]
        return Composite({GROUP: group})

    def info_spec(self, env: EnvBase) -> Composite | None:
        spec = env.full_observation_spec_unbatched
        return Composite({GROUP: Composite({"info": spec[GROUP, "info"].clone()},
                                           shape=spec[GROUP].shape)})

    def state_spec(self, env: EnvBase) -> Composite | None:
        return None

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec_unbatched

    def action_mask_spec(self, env: EnvBase) -> Composite | None:
        return None

    def get_env_transforms(self, env: EnvBase) -> list[Transform]:
        return [TokensWithMask()] if self.task_config.observation == "set" else []

    @staticmethod
    def env_name() -> str:
        return ENV_NAME

    @staticmethod
    def log_info(batch) -> dict[str, float]:
        """The share of the UAVs that ended in this batch that arrived."""
        ended = batch.get(("next", GROUP, "done"))[..., 0] & ~batch.get((GROUP, "done"))[..., 0]
        if not ended.any():
            return {}
        status = batch.get(("next", GROUP, "info", "status"))
        return {f"collection/{GROUP}/arrival_rate":
                float((status[ended] == ARRIVED).float().mean())}


class MjCorridorTask(Task):
    """The mjcorridor tasks; YAML defaults in benchmarl_conf/task/mjcorridor/ (beside this file)."""

    CTTC = None
    RANDOM4 = None
    HTRANSRL_TRAIN = None
    HTRANSRL_L20 = None
    HTRANSRL_L21 = None

    @staticmethod
    def associated_class():
        return MjCorridorClass

    def get_from_yaml(self, path: str | None = None) -> TaskClass:
        path = path or str(CONF / "task" / ENV_NAME / f"{self.name.lower()}.yaml")
        config = _read_yaml_config(path)
        return self.get_task(config=asdict(TaskConfig(**config)))


TASKS = {f"{ENV_NAME}/{task.name.lower()}": task for task in MjCorridorTask}


def register() -> None:
    """Make the tasks known to BenchMARL (its task registry and Hydra schemas) as
    ``mjcorridor/<name>``, like its own environments."""
    from hydra.core.config_store import ConfigStore

    tasks = benchmarl.environments.tasks
    tasks[:] = [t for t in tasks if t.env_name() != ENV_NAME] + [MjCorridorTask]
    benchmarl.environments.task_config_registry.update(TASKS)
    ConfigStore.instance().store(name=f"{ENV_NAME}_config", group="task", node=TaskConfig)


register()


def get_task(name: str, **overrides) -> MjCorridorClass:
    """The task ``mjcorridor/<name>`` (or just ``<name>``) with its YAML defaults, updated."""
    key = name if "/" in name else f"{ENV_NAME}/{name}"
    if key not in TASKS:
        raise ValueError(f"unknown task {name!r}: use one of {', '.join(TASKS)}")
    task = TASKS[key].get_from_yaml()
    task.config = asdict(TaskConfig(**{**task.config, **overrides}))
    return task


# ---------------------------------------------------------------------- stopping on time
class TimeUp(KeyboardInterrupt):
    """Raised by TimeLimit to end Experiment.run, which handles it as a graceful stop."""


class TimeLimit(Callback):
    """Ends the run before the first iteration that would end past `minutes` of wall time
    (from setup; an iteration is assumed to take as long as the last one), writing a
    checkpoint first if the experiment checkpoints at its end."""

    def __init__(self, minutes: float):
        super().__init__()
        self.minutes = minutes
        self.start = self.last = time.monotonic()

    def on_setup(self):
        self.start = self.last = time.monotonic()

    def on_train_end(self, training_td, group: str):
        now = time.monotonic()
        iteration, self.last = now - self.last, now
        if now + iteration - self.start < 60.0 * self.minutes:
            return
        if self.experiment.config.checkpoint_at_end:
            self.experiment._save_experiment()
        raise TimeUp(f"time limit of {self.minutes} minutes: stopped after "
                     f"{self.experiment.total_frames} frames, {(now - self.start) / 60:.1f} "
                     f"minutes")


# ---------------------------------------------------------------------- the policy adapter
class BenchMARLPolicy:
    """A trained BenchMARL policy (its actor: a decentralised, parameter-shared network) as a
    mjcorridor Policy, for ``mjc.evaluate`` and everything else that takes one.

    The actor was built for the trained N; any other N (any leading dims) is flown by
    packing the UAVs into rows of the trained N (padding the last), which is exact for
    shared parameters and per-UAV inputs.
    """

    def __init__(self, policy, n_agents: int, env_config: EnvConfig,
                 observation: str = "flat"):
        self.policy, self.n_agents = policy, n_agents
        self.env_config, self.observation = env_config, observation

    @classmethod
    def from_experiment(cls, experiment: Experiment) -> BenchMARLPolicy:
        env = _base(experiment.test_env)
        return cls(experiment.policy, len(experiment.group_map[GROUP]), env.config,
                   experiment.task.task_config.observation)

    def _inputs(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        if self.observation == "flat":
            return {"observation": flat_observation(obs)}
        tokens = np.asarray(obs["neighbors"], dtype=np.float32)
        mask = np.asarray(obs["mask"]).astype(np.float32)
        return {"self": np.asarray(obs["self"], dtype=np.float32),
                "tokens": np.concatenate([tokens, mask[..., None]], axis=-1)}

    @torch.no_grad()
    def act(self, obs: dict[str, np.ndarray], deterministic: bool = True) -> np.ndarray:
        inputs = self._inputs(obs)
        lead = np.asarray(obs["self"]).shape[:-1]
        count = int(np.prod(lead))
        rows = -(-count // self.n_agents)
        entries = {}
        for key, value in inputs.items():
            flat = value.reshape(count, *value.shape[len(lead):])
            padded = np.zeros((rows * self.n_agents, *flat.shape[1:]), dtype=np.float32)
            padded[:count] = flat
            entries[key] = torch.from_numpy(padded.reshape(rows, self.n_agents,
                                                           *flat.shape[1:]))
        device = next(self.policy.parameters()).device
        td = TensorDict({GROUP: TensorDict(entries, batch_size=(rows, self.n_agents))},
                        batch_size=(rows,)).to(device)
        kind = ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM
        with set_exploration_type(kind):
            action = self.policy(td).get((GROUP, "action"))
        action = action.reshape(rows * self.n_agents, 3)[:count].cpu().numpy()
        return np.clip(action.astype(np.float64), 0.0, 1.0).reshape(*lead, 3)


CONFIG_TAG, NN_TAG = "benchmarl config", "torch.nn class"
"""Keys that mark, in an exported file, a BenchMARL config (its class name and fields) and
a torch.nn class (its name): what the file holds instead of the pickled objects."""
CONFIGS = {cls.__name__: cls for cls in (
    *benchmarl.algorithms.algorithm_config_registry.values(),
    *benchmarl.models.model_config_registry.values(), benchmarl.models.SequenceModelConfig)}
"""The config classes an exported file may name (BenchMARL's algorithms and models)."""


def to_plain(value, where: str):
    """`value` (a BenchMARL config, with torch.nn classes in its fields) as plain values that
    torch.load(weights_only=True) reads (inverse: ``from_plain``); ValueError naming the
    field `where` of anything else (a class outside torch.nn, an object)."""
    if dataclasses.is_dataclass(value) and CONFIGS.get(type(value).__name__) is type(value):
        return {CONFIG_TAG: type(value).__name__, **{
            f.name: to_plain(getattr(value, f.name), f"{where}.{f.name}")
            for f in dataclasses.fields(value)}}
    if isinstance(value, type) and getattr(torch.nn, value.__name__, None) is value:
        return {NN_TAG: value.__name__}
    if isinstance(value, dict):
        return {k: to_plain(v, f"{where}.{k}") for k, v in value.items()}
    if isinstance(value, list | tuple):
        return type(value)(to_plain(v, f"{where}[{i}]") for i, v in enumerate(value))
    if value is None or isinstance(value, bool | int | float | str):
        return value
    raise ValueError(f"{where} is a {type(value).__name__!r}, which a weights-only policy "
                     "file cannot hold (BenchMARL configs, torch.nn classes and plain values)")


def from_plain(value, where: str):
    """The configs and torch.nn classes that ``to_plain`` wrote, rebuilt (only the classes
    of CONFIGS and of torch.nn are ever named); ValueError naming the field `where`."""
    if isinstance(value, dict) and CONFIG_TAG in value:
        fields = {k: from_plain(v, f"{where}.{k}") for k, v in value.items() if k != CONFIG_TAG}
        cls = CONFIGS.get(value[CONFIG_TAG])
        if cls is None:
            raise ValueError(f"{where} names the config {value[CONFIG_TAG]!r}, which is not "
                             "one of BenchMARL's")
        try:
            return cls(**fields)
        except TypeError as err:
            raise ValueError(f"{where}: {err}") from None
    if isinstance(value, dict) and NN_TAG in value:
        cls = getattr(torch.nn, str(value[NN_TAG]), None)
        if not (isinstance(cls, type) and issubclass(cls, torch.nn.Module)):
            raise ValueError(f"{where} names {value[NN_TAG]!r}, which is no torch.nn module")
        return cls
    if isinstance(value, dict):
        return {k: from_plain(v, f"{where}.{k}") for k, v in value.items()}
    if isinstance(value, list | tuple):
        return type(value)(from_plain(v, f"{where}[{i}]") for i, v in enumerate(value))
    return value


def export_policy(experiment: Experiment, path: str | Path) -> Path:
    """Write what ``load_policy`` needs to rebuild the experiment's policy, weights-only
    (tensors and plain values, so loading it runs nothing): the task, algorithm and model
    configs and the policy's weights (no critic, buffers or optimisers)."""
    return save_checkpoint(path, {
        "format": EXPORT_FORMAT, "task": experiment.task.name,
        "task_config": dict(experiment.task.config),
        "algorithm_config": to_plain(experiment.algorithm_config, "algorithm_config"),
        "model_config": to_plain(experiment.model_config, "model_config"),
        "critic_model_config": to_plain(experiment.critic_model_config,
                                        "critic_model_config"),
        "seed": experiment.seed,
        "share_policy_params": experiment.config.share_policy_params,
        "total_frames": experiment.total_frames,
        "policy": {k: v.detach().cpu() for k, v in experiment.policy.state_dict().items()}})


LOG_COLUMNS = {"frames": "counters_total_frames", "seconds": "timers_total_time",
               "episode_reward_mean": "collection_reward_episode_reward_mean",
               "arrival_rate": f"collection_{GROUP}_arrival_rate",
               "eval_episode_reward_mean": "eval_reward_episode_reward_mean"}
"""Columns of ``training_log`` and the BenchMARL csv scalars they come from."""


def training_log(experiment: Experiment, path: str | Path) -> Path | None:
    """One CSV of the run's per-iteration scalars (LOG_COLUMNS) from BenchMARL's csv logger
    (None if the run logged no csv)."""
    folders = list(Path(experiment.folder_name).glob("*/scalars"))
    if not folders:
        return None
    columns: dict[str, dict[int, str]] = {}
    for name, scalar in LOG_COLUMNS.items():
        file = folders[0] / f"{scalar}.csv"
        if file.exists():
            rows = (line.split(",", 1) for line in file.read_text().split())
            columns[name] = {int(step): value for step, value in rows}
    steps = sorted({step for values in columns.values() for step in values})
    lines = [",".join(["iteration", *columns])]
    lines += [",".join([str(step), *(values.get(step, "") for values in columns.values())])
              for step in steps]
    path = Path(path)
    path.write_text("\n".join(lines) + "\n")
    return path


def quiet_config(folder: str | Path, **changes) -> ExperimentConfig:
    """BenchMARL's default experiment config with nothing logged, evaluated or saved."""
    config = ExperimentConfig.get_from_yaml()
    quiet = dict(loggers=[], create_json=False, evaluation=False, render=False,
                 checkpoint_at_end=False, checkpoint_interval=0, save_folder=str(folder),
                 on_policy_n_envs_per_worker=1, off_policy_n_envs_per_worker=1)
    for key, value in {**quiet, **changes}.items():
        setattr(config, key, value)
    return config


def _rebuilt(data: dict, folder: str) -> Experiment:
    """The quiet Experiment (run folder `folder`) of an exported file's contents, configs
    rebuilt, with its weights loaded."""
    task = MjCorridorTask[data["task"]].get_task(config=data["task_config"])
    experiment = Experiment(
        task=task, algorithm_config=data["algorithm_config"], model_config=data["model_config"],
        critic_model_config=data["critic_model_config"], seed=data["seed"],
        config=quiet_config(folder, share_policy_params=data["share_policy_params"]))
    try:
        experiment.policy.load_state_dict(data["policy"])
    except BaseException:
        experiment.close()
        raise
    return experiment


def _exported(path: Path, data: dict, folder: str) -> Experiment:
    """The Experiment of an exported file's contents; ValueError naming the file when they
    do not load."""
    try:
        configs = {key: from_plain(data[key], key) for key in (
            "algorithm_config", "model_config", "critic_model_config")}
        return _rebuilt({**data, **configs}, folder)
    except (KeyError, TypeError, ValueError, AttributeError, RuntimeError) as err:
        why = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise ValueError(f"{path} is not a BenchMARL policy file that loads ({why})") from None


def _trusted(path: Path, folder: str) -> Experiment:
    """The Experiment of a file that needs pickles (trusted by the caller): a v1 export, or
    a BenchMARL checkpoint, whose run folder around it holds its configs pickled."""
    data = torch.load(path, map_location="cpu", weights_only=False)
    if isinstance(data, dict) and data.get("format") == PICKLED_FORMAT:
        return _rebuilt(data, folder)
    return Experiment.reload_from_file(
        str(path), experiment_patch=dict(loggers=[], create_json=False, evaluation=False,
                                         render=False))


def _is_checkpoint(data: object) -> bool:
    """Whether weights-only contents are a BenchMARL checkpoint (Experiment.state_dict)."""
    return isinstance(data, dict) and "state" in data and any(
        str(k).startswith("loss_") for k in data)


UNTRUSTED = ("loading a pickle can run any code: pass trust_pickle=True (--trust-pickle) "
             "only for a file you trust, or convert it once with `python -m train.benchmarl "
             "export`")


@contextlib.contextmanager
def opened(path: str | Path, trust_pickle: bool = False) -> Iterator[Experiment]:
    """The Experiment a policy file (``export_policy``) or, with trust_pickle, a file that
    needs pickles holds, closed afterwards. Without trust_pickle nothing in the file runs:
    a pickle (a v1 export) or a BenchMARL checkpoint (its configs are pickled beside it) is
    refused in one line, like anything that is not a policy file (ValueError naming the
    file)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"policy file {path} {cli.absent(path)}")
    try:
        data = read_weights_only(path)
    except PickledObjects:
        if not trust_pickle:
            raise ValueError(f"{path} holds pickled Python objects (a policy exported before "
                             f"weights-only files, or another program's), and {UNTRUSTED}"
                             ) from None
        data = None
    except NotACheckpoint as err:
        raise ValueError(f"{path} is not a BenchMARL policy file or checkpoint "
                         f"({err.why})") from None
    exported = isinstance(data, dict) and data.get("format") == EXPORT_FORMAT
    if _is_checkpoint(data) and not trust_pickle:
        raise ValueError(f"{path} is a BenchMARL checkpoint, whose configs are pickled in its "
                         f"run folder (config.pkl), and {UNTRUSTED}")
    if not (exported or data is None or _is_checkpoint(data)):
        raise ValueError(f"{path} is not a BenchMARL policy file or checkpoint (no "
                         f"{EXPORT_FORMAT} marker)")
    with tempfile.TemporaryDirectory() as folder:
        experiment = _exported(path, data, folder) if exported else _trusted(path, folder)
        try:
            yield experiment
        finally:
            experiment.close()


def load_policy(path: str | Path, trust_pickle: bool = False) -> BenchMARLPolicy:
    """A BenchMARLPolicy from a file written by ``export_policy`` (``export=``); with
    trust_pickle also from a file that needs pickles: a BenchMARL checkpoint
    (``<run>/checkpoints/checkpoint_<frames>.pt``, its run folder around it) or a v1 export.
    Anything else is a one-line ValueError (``opened``)."""
    with opened(path, trust_pickle) as experiment:
        return BenchMARLPolicy.from_experiment(experiment)


def convert(source: str | Path, target: str | Path, trust_pickle: bool = False) -> Path:
    """Write the weights-only policy file of `source` (a BenchMARL checkpoint or a v1 export:
    they need pickles, so trust_pickle) to `target`."""
    with opened(source, trust_pickle) as experiment:
        return export_policy(experiment, target)


# ---------------------------------------------------------------------- entry point
def experiment_from_hydra(cfg, task_name: str, callbacks=()) -> Experiment:
    """benchmarl.hydra_config.load_experiment_from_hydra, with our task loader."""
    from benchmarl.hydra_config import (
        load_algorithm_config_from_hydra,
        load_experiment_config_from_hydra,
        load_model_config_from_hydra,
    )
    from omegaconf import OmegaConf

    if task_name not in TASKS:
        raise ValueError(f"unknown task {task_name!r}: use one of {', '.join(TASKS)}")
    task_cfg = OmegaConf.to_object(cfg.task)
    task_cfg = asdict(task_cfg) if not isinstance(task_cfg, dict) else task_cfg
    task = TASKS[task_name].get_task(config=asdict(TaskConfig(**task_cfg)))
    return Experiment(task=task, algorithm_config=load_algorithm_config_from_hydra(cfg.algorithm),
                      model_config=load_model_config_from_hydra(cfg.model),
                      critic_model_config=load_model_config_from_hydra(cfg.critic_model),
                      seed=cfg.seed, config=load_experiment_config_from_hydra(cfg.experiment),
                      callbacks=list(callbacks))


def run(cfg, task_name: str) -> Experiment:
    """Train as configured; returns the (closed) experiment."""
    if cfg.get("threads"):
        torch.set_num_threads(int(cfg.threads))
    callbacks = [TimeLimit(float(cfg.time_limit))] if cfg.get("time_limit") else []
    print(f"time limit: {cfg.time_limit} minutes (time_limit=null runs to max_n_frames)"
          if callbacks else "no time limit: runs to experiment.max_n_frames", flush=True)
    experiment = experiment_from_hydra(cfg, task_name, callbacks)
    try:
        experiment.run()
    except TimeUp as stop:
        print(f"\n{stop}")
    print(f"run folder: {experiment.folder_name}")
    if cfg.get("export"):
        print(f"policy written to {export_policy(experiment, cfg.export)}")
        log = training_log(experiment, Path(cfg.export).with_suffix(".csv"))
        if log is not None:
            print(f"training log written to {log}")
    return experiment


# ---------------------------------------------------------------------- Fig. 6 rows
FIG6_UAVS = tuple(range(2, 11))
FIG6_COLUMNS = ("figure", "model", "route", "num_uavs", "episodes", "seed", "arrival_rate",
                "collision_rate", "breach_rate", "timeout_rate", "mean_travel_time")
"""The columns of results/fig6.csv (mjcorridor/evaluation/tables.py), so the rows can be put
together."""


def fig6_rows(policies: dict[str, str | Path], episodes: int = 2000, seed: int = 0,
              uavs=FIG6_UAVS, trust_pickle: bool = False) -> list[dict]:
    """The paper's Fig. 6 protocol (route cttc, test mode, N = 2..10, deterministic,
    per-UAV rates, mjc.evaluate) for each {label: exported policy file}, or checkpoint
    (a pickle: with trust_pickle); every file is loaded before any episode runs."""
    import mjcorridor as mjc

    loaded = {label: load_policy(path, trust_pickle) for label, path in policies.items()}
    rows = []
    for label, policy in loaded.items():
        for n in uavs:
            r = mjc.evaluate(policy, route="cttc", num_uavs=n, episodes=episodes, seed=seed)
            rows.append({"figure": 6, "model": label, "route": "cttc", "num_uavs": n,
                         "episodes": episodes, "seed": seed,
                         **{k: getattr(r, k) for k in FIG6_COLUMNS[6:]}})
            print(f"{label} N={n}: arrival {r.arrival_rate:.3f} collision "
                  f"{r.collision_rate:.3f} breach {r.breach_rate:.3f} timeout "
                  f"{r.timeout_rate:.3f}", flush=True)
    return rows


def write_fig6(rows: list[dict], out: Path) -> None:
    """out.csv (FIG6_COLUMNS) and out.md (arrival rate, model x N)."""
    import csv

    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out.with_suffix(".csv"), "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=FIG6_COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    models = list(dict.fromkeys(r["model"] for r in rows))
    ns = sorted({int(r["num_uavs"]) for r in rows})
    cell = {(r["model"], int(r["num_uavs"])): float(r["arrival_rate"]) for r in rows}
    lines = ["Fig. 6 (BenchMARL baselines): route cttc, per-UAV arrival rate, "
             f"{rows[0]['episodes']} episodes per cell", "",
             "| model \\ N | " + " | ".join(map(str, ns)) + " |", "|---|" + "---|" * len(ns)]
    for m in models:
        lines.append(f"| {m} | " + " | ".join(
            f"{cell[m, n]:.3f}" if (m, n) in cell else "" for n in ns) + " |")
    lines += ["", "Outcome rates per UAV (arrival, collision, breach, timeout) and mean "
              "travel time of the arrived UAVs (env steps):", "",
              "| model | N | arrival | collision | breach | timeout | travel time |",
              "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['model']} | {r['num_uavs']} | " + " | ".join(
            f"{float(r[k]):.3f}" for k in FIG6_COLUMNS[6:10])
            + f" | {float(r['mean_travel_time']):.1f} |")
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")


TRUST_HELP = ("also load files that need pickles (BenchMARL checkpoints, v1 exports): a pickle "
              "can run any code when loaded, so only for files you trust")


def fig6_main(argv: list[str]) -> None:
    """python -m train.benchmarl fig6 LABEL=PATH ... [--episodes E] [--out results/X]"""
    parser = cli.ArgumentParser(prog="mjcorridor benchmarl fig6",
                                description=fig6_rows.__doc__)
    parser.add_argument("policies", nargs="+", metavar="LABEL=PATH",
                        help="a label and an exported BenchMARL policy (or checkpoint) file")
    parser.add_argument("--trust-pickle", action="store_true", help=TRUST_HELP)
    parser.add_argument("--episodes", type=cli.positive_int, default=2000,
                        help="episodes per cell")
    parser.add_argument("--seed", type=int, default=0, help="seed of the episodes")
    parser.add_argument("--out", type=Path, default=Path("out") / "benchmarl_fig6",
                        help="output path without suffix (.csv and .md are written)")
    args = parser.parse_args(argv)
    policies = {}
    for item in args.policies:
        label, sep, path = item.partition("=")
        if not (sep and label and path):
            parser.error(f"{item!r}: expected LABEL=PATH")
        if not Path(path).is_file():
            parser.error(f"policy file {path} {cli.absent(path)}")
        policies[label] = path
    torch.set_num_threads(1)
    rows = fig6_rows(policies, args.episodes, args.seed, trust_pickle=args.trust_pickle)
    write_fig6(rows, args.out)
    print(f"written {args.out.with_suffix('.csv')} and {args.out.with_suffix('.md')}")


def export_main(argv: list[str]) -> None:
    """python -m train.benchmarl export SOURCE TARGET --trust-pickle"""
    parser = cli.ArgumentParser(prog="mjcorridor benchmarl export",
                                description=convert.__doc__)
    parser.add_argument("source", type=Path,
                        help="a BenchMARL checkpoint or a v1 export (they need pickles)")
    parser.add_argument("target", type=Path, help="the weights-only policy file to write")
    parser.add_argument("--trust-pickle", action="store_true", help=TRUST_HELP)
    args = parser.parse_args(argv)
    print(f"policy written to {convert(args.source, args.target, args.trust_pickle)}")


COMMANDS = {"fig6": fig6_main, "export": export_main}


def main(argv: list[str] | None = None) -> None:
    """The command line (``python -m train.benchmarl``, ``mjcorridor benchmarl``): fig6 and
    export here, anything else is Hydra's, which reads sys.argv (so `argv` replaces its
    arguments)."""
    import sys

    if argv is not None:
        sys.argv[1:] = argv
    if sys.argv[1:2] and sys.argv[1] in COMMANDS:
        cli.run(COMMANDS[sys.argv[1]], sys.argv[2:])
        return
    if sys.argv[1:] in (["--help"], ["-h"]):    # Hydra's own help needs a config first
        print(__doc__)
        print("Hydra's options for one configuration: python -m train.benchmarl "
              "algorithm=mappo task=mjcorridor/cttc --help")
        return
    import hydra
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import OmegaConf

    @hydra.main(version_base=None, config_path=str(CONF), config_name="config")
    def hydra_main(cfg) -> None:
        task_name = HydraConfig.get().runtime.choices.task
        print(f"\nAlgorithm: {HydraConfig.get().runtime.choices.algorithm}, Task: {task_name}")
        print(OmegaConf.to_yaml(cfg))
        run(copy.deepcopy(cfg), task_name)

    hydra_main()
