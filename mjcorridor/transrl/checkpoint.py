"""TransRL checkpoints: versioned, weights-only, written atomically, loadable without the
trainer (docs/design.md section 11).

A checkpoint is a ``torch.save`` dict of tensors and plain values only (so it loads with
``torch.load(weights_only=True)``: no pickled code or objects, ever):

    format "mjcorridor-checkpoint", version 2, kind "policy" or "training",
    model (state dict, CPU tensors), model_config, env_config, layout, args, counters,
    and for kind "training" also optimizer, curriculum, rng (numpy and torch states) and
    env (the trainer's episode state: ``CorridorBatch.state_dict`` and returns, arrays as
    tensors; None in physics mode, whose episodes restart on resume).

A *policy* file (what ``assets/policies/`` ships) is a training checkpoint without the
training state. Files of version 1 (mjcorridor 0.1: no format marker) still load as
policies; the environment state they carry (a pickle inside a byte tensor) is never read.
"""

from __future__ import annotations

import dataclasses
import os
import pickle
import tempfile
import warnings
import zipfile
from pathlib import Path

import numpy as np
import torch

from .. import shipped
from ..cli import absent
from ..config import EnvConfig
from ..observations import check_layout, layout, token_dim
from .model import ModelConfig, TransRLNet, TransRLPolicy

FORMAT = "mjcorridor-checkpoint"
VERSION = 2
KINDS = ("policy", "training")
POLICY_KEYS = ("model", "model_config", "env_config", "layout", "args", "counters")
TRAINING_KEYS = POLICY_KEYS + ("optimizer", "curriculum", "rng", "env")


class NotACheckpoint(ValueError):
    """The file is not a mjcorridor checkpoint (the message names the file and why)."""

    def __init__(self, path: str | Path, why: str):
        super().__init__(f"{path} is not a mjcorridor checkpoint ({why})")
        self.path, self.why = path, why

    def __reduce__(self):      # it crosses process pools: rebuilt from its two arguments
        return type(self), (self.path, self.why)


class PickledObjects(NotACheckpoint):
    """The file holds pickled Python objects (loading them could run code): never loaded."""

    def __init__(self, path: str | Path,
                 why: str = "it holds pickled Python objects, which are never loaded"):
        super().__init__(path, why)


def env_config_to_dict(config: EnvConfig) -> dict:
    """EnvConfig -> nested dict of plain values (inverse: ``env_config_from_dict``)."""
    return dataclasses.asdict(config)


def env_config_from_dict(data: dict) -> EnvConfig:
    """Rebuild a stored EnvConfig. Sections and fields are those of the dataclasses; one
    missing from `data` (written before it existed) takes its default. ValueError names a
    section or field that this version does not know."""
    unknown = sorted(set(data) - {f.name for f in dataclasses.fields(EnvConfig)})
    if unknown:
        raise ValueError(f"env_config has an unknown section {unknown[0]!r}")
    sections = {}
    for section in dataclasses.fields(EnvConfig):
        if section.default_factory is dataclasses.MISSING:   # a plain value: the backend
            sections.update({section.name: data[section.name]} if section.name in data else {})
            continue
        default = section.default_factory()
        values = dict(data.get(section.name, {}))
        names = {f.name for f in dataclasses.fields(default)}
        if extra := sorted(set(values) - names):
            raise ValueError(f"env_config.{section.name} has an unknown field {extra[0]!r}")
        for name, value in values.items():
            if isinstance(getattr(default, name), tuple):
                values[name] = tuple(value)
        sections[section.name] = dataclasses.replace(default, **values)
    return EnvConfig(**sections)


def map_nested(obj, leaf):
    """A copy of nested dicts / lists / tuples with leaf(x) in place of every other value."""
    if isinstance(obj, dict):
        return {k: map_nested(v, leaf) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return type(obj)(map_nested(v, leaf) for v in obj)
    return leaf(obj)


def to_cpu(obj):
    """Every tensor of a nested structure moved to the CPU."""
    return map_nested(obj, lambda x: x.detach().cpu() if isinstance(x, torch.Tensor) else x)


def arrays_to_tensors(obj):
    """Every numpy array of a nested structure as a tensor (so that it loads with
    weights_only; inverse: ``tensors_to_arrays``)."""
    return map_nested(obj, lambda x: torch.from_numpy(x.copy()) if isinstance(x, np.ndarray)
                      else x)


def tensors_to_arrays(obj):
    """Every tensor of a nested structure as a numpy array."""
    return map_nested(obj, lambda x: x.numpy() if isinstance(x, torch.Tensor) else x)


def make_checkpoint(kind: str, **parts) -> dict:
    """The dict to save: format marker, version, kind and exactly the parts of that kind."""
    if kind not in KINDS:
        raise ValueError(f"checkpoint kind must be one of {KINDS}, got {kind!r}")
    keys = TRAINING_KEYS if kind == "training" else POLICY_KEYS
    if missing := [k for k in keys if k not in parts]:
        raise ValueError(f"a {kind} checkpoint needs {missing}")
    if extra := sorted(set(parts) - set(keys)):
        raise ValueError(f"a {kind} checkpoint does not hold {extra}")
    return {"format": FORMAT, "version": VERSION, "kind": kind, **to_cpu(parts)}


def policy_only(ckpt: dict) -> dict:
    """The policy checkpoint of a training (or version 1) checkpoint: same weights and
    configs, no optimiser, curriculum, RNG or environment state."""
    return make_checkpoint("policy", **{k: ckpt.get(k, {}) for k in POLICY_KEYS})


def export_policy(source: str | Path, target: str | Path) -> Path:
    """Write the policy checkpoint of `source` (a run's checkpoint) to `target`: what to
    ship or share (no optimiser, curriculum, RNG or episode state)."""
    return save_checkpoint(target, policy_only(load_checkpoint(source)))


def save_checkpoint(path: str | Path, payload: dict) -> Path:
    """Write payload to path atomically (temp file in the same folder, then os.replace)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save(payload, f)
        os.chmod(tmp, 0o644)  # mkstemp makes it owner-only; a checkpoint is meant to be shared
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


MSDOS_FOLDER = 0x10
"""The folder bit of a zip directory entry's external attributes."""


def _check_archive(path: Path) -> None:
    """Refuse a file that is not a whole, undamaged zip archive (what torch.save writes):
    torch.load reads the records without checking their CRC-32s, so one flipped byte in the
    tensor data would load as a changed weight. Every record is read and its CRC-32 checked
    here, and none may be marked a folder (the MS-DOS attribute bit of its directory entry,
    which torch's reader honours): torch reads such a record as empty, and its tensor would
    hold whatever memory it was given."""
    try:
        archive = zipfile.ZipFile(path)
    except Exception:   # no zip end record, or a damaged one (BadZipFile, OSError, ...)
        raise NotACheckpoint(path, "not a torch file, or truncated") from None
    try:
        with archive:
            bad = next((r.filename for r in archive.infolist()
                        if r.external_attr & MSDOS_FOLDER or r.is_dir()), None)
            bad = bad or archive.testzip()
    except Exception:   # a damaged header fails in many ways (zlib, NotImplementedError, ...)
        bad = "its zip directory"
    if bad is not None:
        raise NotACheckpoint(path, f"damaged: {bad} fails its CRC-32 or header check")


def read_weights_only(path: str | Path) -> object:
    """What a torch file holds, read without running anything: its archive checked
    (``_check_archive``), then torch.load with weights_only=True (tensors and plain values
    only). Any failure is NotACheckpoint in our words; PickledObjects (one) for a file
    holding pickled objects, which are not loaded."""
    path = Path(path)
    _check_archive(path)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")   # torch warns about pickle protocols of odd files
            return torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as err:
        if "Unsupported global" in str(err):
            raise PickledObjects(path) from None
        raise NotACheckpoint(path, "not a torch file, or damaged") from None
    except Exception:   # the weights-only unpickler fails on arbitrary bytes in many ways
        raise NotACheckpoint(path, "not a torch file, or truncated") from None


def load_checkpoint(path: str | Path, kind: str | None = None) -> dict:
    """The checkpoint dict (tensors on the CPU), checked: NotACheckpoint (a ValueError)
    naming the file for anything else (a damaged archive too: every record's CRC-32 is
    checked); `kind` ("training") also requires the training state.
    Version 1 files come back as policy checkpoints."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"checkpoint {str(path)!r} {absent(path)}")
    ckpt = read_weights_only(path)
    if not isinstance(ckpt, dict):
        raise NotACheckpoint(path, f"it holds a {type(ckpt).__name__}, not a dict")
    if "format" not in ckpt and all(k in ckpt for k in POLICY_KEYS[:4]):
        ckpt = policy_only(ckpt)          # version 1: written before the format marker
    if ckpt.get("format") != FORMAT:
        raise NotACheckpoint(path, "no mjcorridor format marker")
    version = ckpt.get("version")
    if not isinstance(version, int) or not 1 <= version <= VERSION:
        raise NotACheckpoint(path, f"format version {version!r}; this mjcorridor reads "
                                   f"versions 1 to {VERSION}")
    if ckpt.get("kind") not in KINDS:
        raise NotACheckpoint(path, f"unknown kind {ckpt.get('kind')!r}")
    keys = TRAINING_KEYS if ckpt["kind"] == "training" else POLICY_KEYS
    if missing := [k for k in keys if k not in ckpt]:
        raise NotACheckpoint(path, f"missing {', '.join(missing)}")
    if kind == "training" and ckpt["kind"] != "training":
        raise ValueError(f"{path} is a policy checkpoint: it holds no training state to "
                         "resume from (train a new run, or resume from a run's checkpoints/)")
    return ckpt


WIDENED = "h2.0.weight"
"""The one weight whose shape depends on the token width: H2's first linear layer."""


def initial_state(ckpt: dict, env_config: EnvConfig) -> dict[str, torch.Tensor]:
    """The model state of a checkpoint, for a run on env_config whose observation may
    extend the checkpoint's: token fields appended after the checkpoint's (the obstacle type
    flags) enter with zero weights, so the network computes what it did until it learns to
    use them; a different max_neighbors is allowed (the encoder works on sets). ValueError
    naming the first other difference (check_layout's message)."""
    trained, wanted = ckpt["layout"], layout(env_config.observation)
    old, new = trained["token_fields"], wanted["token_fields"]
    if new[:len(old)] != old:
        raise ValueError(f"checkpoint was trained with token_fields={old!r}, the env has "
                         f"{new!r} (only fields appended at the end can be added)")
    check_layout({**trained, "token_fields": new, "max_neighbors": wanted["max_neighbors"]},
                 env_config)
    state = dict(ckpt["model"])
    weight = state[WIDENED]
    extra = token_dim(env_config.observation) - weight.shape[1]
    state[WIDENED] = torch.cat([weight, weight.new_zeros(weight.shape[0], extra)], dim=1)
    return state


def load_policy(path: str | Path, env_config: EnvConfig | None = None,
                device: str = "cpu") -> TransRLPolicy:
    """Rebuild a TransRL policy from a checkpoint alone: a file, or the name of a shipped
    policy ("transrl-4", from any directory: mjcorridor.shipped; an unknown name is a
    ValueError listing the shipped ones).

    env_config: if given, the checkpoint's observation layout must match it (ValueError
    naming the field otherwise). The policy's ``env_config`` is the one it was trained with.
    """
    path = shipped.resolve(path)
    ckpt = load_checkpoint(path)
    try:
        trained = env_config_from_dict(ckpt["env_config"])
        net = TransRLNet(ModelConfig(**ckpt["model_config"]))
        net.load_state_dict(ckpt["model"])
    except (TypeError, ValueError, RuntimeError) as err:
        raise NotACheckpoint(path, f"its model does not load: {str(err).splitlines()[0]}"
                             ) from None
    if env_config is not None:
        check_layout(ckpt["layout"], env_config)
    net.to(device).eval()
    return TransRLPolicy(net, device, ckpt["layout"], trained)
