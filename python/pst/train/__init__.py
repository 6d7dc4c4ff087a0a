"""The one training loop, its configuration and checkpoints, and the `Agent` that acts from a checkpoint."""

from pst.device import resolve_device
from pst.train.agent import Agent
from pst.train.checkpoint import load_checkpoint
from pst.train.config import TrainConfig, paper_config
from pst.train.loop import CHECKPOINT_NAME, RUN_JSON_NAME, TrainResult, train

__all__ = [
    "Agent",
    "CHECKPOINT_NAME",
    "RUN_JSON_NAME",
    "TrainConfig",
    "TrainResult",
    "load_checkpoint",
    "paper_config",
    "resolve_device",
    "train",
]
