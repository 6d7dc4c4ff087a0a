"""Atomic checkpoint files, and the versions recorded with every run.

A checkpoint is a dict of plain types and tensors, loaded with `weights_only=True` (no
pickled code). It holds everything a run needs to resume and an agent needs to act:

    format: int                 CHECKPOINT_FORMAT
    train_config: dict          TrainConfig.to_dict()
    space: dict                 ProblemSpace.to_dict()
    dims: {"d_in", "d_out"}
    feature_names: list[str]
    normalizer: {"x": state dict, "y": state dict}
    model: state dict           the trained weights
    ema: {"model", "updates"} | None
    optimizer, lr_scheduler: state dicts
    rng: {"python", "numpy", "torch", "cuda", "shuffle"}
    epoch: int                  epochs completed
    losses: list[float]         mean training loss of each completed epoch
    seed: int
    dataset_sha256: str         fingerprint of the transformed dataset (x, y)
    versions: dict
"""

from __future__ import annotations

import os
import platform
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pst.fileio import write_atomic

CHECKPOINT_FORMAT = 1


def versions() -> dict[str, str]:
    """Versions of pst, torch, numpy and python."""
    import pst

    return {
        "pst": str(pst.__version__),
        "torch": str(torch.__version__),
        "numpy": str(np.__version__),
        "python": platform.python_version(),
    }


def save_checkpoint(state: dict[str, Any], path: str | os.PathLike) -> None:
    """`torch.save` `state` to `path` atomically."""
    write_atomic(path, lambda f: torch.save(state, f))


def load_checkpoint(path: str | os.PathLike, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """A checkpoint written by the training loop; ValueError if it is not one."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"path: no checkpoint at {path}")
    state = torch.load(path, map_location=map_location, weights_only=True)
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"path: {path} is not a pst checkpoint of format {CHECKPOINT_FORMAT}")
    return state
