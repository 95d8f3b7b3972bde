"""TransRL checkpoints: written atomically, loadable without the trainer.

A checkpoint is a ``torch.save`` dict with (at least) ``model`` (state dict, CPU tensors),
``model_config`` and ``env_config`` (dicts), ``layout`` (``observations.layout``) and
``args``; the trainer adds optimiser, curriculum, RNG and env state for resuming.
Everything that ``load_policy`` reads is loadable with ``weights_only=True``.
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
from pathlib import Path

import torch

from ..config import (
    CorridorSampling,
    EnvConfig,
    Limits,
    ObservationConfig,
    PhysicsConfig,
    Rewards,
    SpawnConfig,
)
from ..observations import check_layout
from .model import ModelConfig, TransRLNet, TransRLPolicy

_ENV_PARTS = {"limits": Limits, "corridors": CorridorSampling, "rewards": Rewards,
              "observation": ObservationConfig, "spawn": SpawnConfig, "physics": PhysicsConfig}


def env_config_to_dict(config: EnvConfig) -> dict:
    """EnvConfig -> nested dict of plain values (inverse: ``env_config_from_dict``)."""
    return dataclasses.asdict(config)


def env_config_from_dict(data: dict) -> EnvConfig:
    """Rebuild the EnvConfig stored in a checkpoint."""
    parts = {}
    for name, cls in _ENV_PARTS.items():
        values = dict(data[name])
        if name == "physics":
            values["wind"] = tuple(values["wind"])
        parts[name] = cls(**values)
    return EnvConfig(**parts)


def to_cpu(obj):
    """A copy of nested dicts / lists / tuples with every tensor moved to the CPU."""
    if isinstance(obj, torch.Tensor):
        return obj.detach().cpu()
    if isinstance(obj, dict):
        return {k: to_cpu(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return type(obj)(to_cpu(v) for v in obj)
    return obj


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


def load_checkpoint(path: str | Path) -> dict:
    """The checkpoint dict (tensors on the CPU); a clear error if the file is missing."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"checkpoint {str(path)!r} does not exist")
    return torch.load(path, map_location="cpu", weights_only=True)


def load_policy(path: str | Path, env_config: EnvConfig | None = None,
                device: str = "cpu") -> TransRLPolicy:
    """Rebuild a TransRL policy from a checkpoint alone.

    env_config: if given, the checkpoint's observation layout must match it (ValueError
    naming the field otherwise). The policy's ``env_config`` is the one it was trained with.
    """
    ckpt = load_checkpoint(path)
    missing = sorted({"model", "model_config", "layout", "env_config"} - set(ckpt))
    if missing:
        raise ValueError(f"{str(path)!r} is not a TransRL checkpoint (missing {missing})")
    if env_config is not None:
        check_layout(ckpt["layout"], env_config)
    net = TransRLNet(ModelConfig(**ckpt["model_config"]))
    net.load_state_dict(ckpt["model"])
    net.to(device).eval()
    return TransRLPolicy(net, device, ckpt["layout"], env_config_from_dict(ckpt["env_config"]))
