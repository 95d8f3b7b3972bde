"""TransRL: the transformer actor-critic of the paper (Fig. 2) and its checkpoints."""

from .checkpoint import (
    NotACheckpoint,
    check_layout,
    export_policy,
    load_checkpoint,
    load_policy,
    save_checkpoint,
)
from .model import ModelConfig, TransRLNet, TransRLPolicy

__all__ = ["ModelConfig", "NotACheckpoint", "TransRLNet", "TransRLPolicy", "check_layout",
           "export_policy", "load_checkpoint", "load_policy", "save_checkpoint"]
