"""TransRL: the transformer actor-critic of the paper (Fig. 2) and its checkpoints."""

from .checkpoint import check_layout, load_checkpoint, load_policy, save_checkpoint
from .model import ModelConfig, TransRLNet, TransRLPolicy

__all__ = ["ModelConfig", "TransRLNet", "TransRLPolicy", "check_layout", "load_checkpoint",
           "load_policy", "save_checkpoint"]
