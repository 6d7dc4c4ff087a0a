"""Per-feature affine normalisation, fitted on the problem-space-transformed dataset.

The statistics must come from the data *after* the problem-space transform: relative
(end-effector-frame) actions have nothing in common with world-frame statistics, and
normalising them with those is a bug the peers ship. `Normalizer.fit` therefore takes the
network's inputs and targets themselves, as `pst.data.windows.make_dataset` returns them.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Literal

import numpy as np
import torch
from torch import nn

if TYPE_CHECKING:
    from pst.transforms.problem_space import ColumnPool

NormMode = Literal["standard", "minmax"]
"""`standard`: zero mean, unit std (the paper's MLP); `minmax`: each feature's range onto
[-1, 1] (Chi et al.'s Diffusion Policy, whose sampler clips to that range)."""

RANGE_EPS = 1e-4
"""A feature whose std (standard) or range (minmax) is below this, in the feature's own unit,
is treated as constant: it is only shifted (to 0), never scaled up, so a fixed target or a
zero end-effector pose does not become noise amplified by 1/1e-12."""


class Normalizer(nn.Module):
    """`normalize(v) = v * scale + offset`, per feature (the last axis).

    Buffers (saved in the module's state dict and so in every checkpoint):
        scale: `(D,)`, offset: `(D,)`, float32.
    """

    scale: torch.Tensor
    offset: torch.Tensor

    def __init__(self, scale: torch.Tensor, offset: torch.Tensor):
        super().__init__()
        if scale.ndim != 1 or scale.shape != offset.shape:
            raise ValueError(
                f"scale, offset: expected two (D,) tensors, got {tuple(scale.shape)} and {tuple(offset.shape)}"
            )
        self.register_buffer("scale", scale.to(torch.float32).clone())
        self.register_buffer("offset", offset.to(torch.float32).clone())

    @classmethod
    def fit(cls, data: np.ndarray, mode: NormMode, pools: Sequence[ColumnPool] = ()) -> Normalizer:
        """Statistics per feature of `data (..., D)`, pooled over every leading axis
        (samples, and the chunk axis of action targets). Computed in float64.

        `pools` (`ProblemSpace.input_pools`): groups of columns that share one map, fitted on
        their values together (only where their weight columns are 1, when they have some),
        or left as they are (`identity`): the coordinates of a cloud's points, its mask."""
        data = np.asarray(data, dtype=np.float64)
        if data.ndim < 2 or data.shape[0] == 0:
            raise ValueError(f"data: expected (N, ..., D) with N > 0, got shape {data.shape}")
        flat = data.reshape(-1, data.shape[-1])
        if not np.all(np.isfinite(flat)):
            raise ValueError("data: contains NaN or inf")
        if mode == "standard":
            center, spread = flat.mean(axis=0), flat.std(axis=0)
            constant = spread < RANGE_EPS
            scale = np.where(constant, 1.0, 1.0 / np.where(constant, 1.0, spread))
            offset = -center * scale
        elif mode == "minmax":
            lo, hi = flat.min(axis=0), flat.max(axis=0)
            spread = hi - lo
            constant = spread < RANGE_EPS
            scale = np.where(constant, 1.0, 2.0 / np.where(constant, 1.0, spread))
            # A constant feature maps to 0, the middle of [-1, 1].
            offset = np.where(constant, -lo, -1.0 - lo * scale)
        else:
            raise ValueError(f"mode: expected 'standard' or 'minmax', got {mode!r}")
        for pool in pools:
            cols = list(pool.columns)
            if pool.identity:
                scale[cols], offset[cols] = 1.0, 0.0
                continue
            values = flat[:, cols]
            if pool.weights is not None:
                values = values[flat[:, list(pool.weights)] == 1.0]
            if values.size == 0:
                scale[cols], offset[cols] = 1.0, 0.0
                continue
            one = cls.fit(values.reshape(-1, 1), mode)
            scale[cols], offset[cols] = float(one.scale[0]), float(one.offset[0])
        return cls(torch.from_numpy(scale), torch.from_numpy(offset))

    @classmethod
    def from_state_dict(cls, state: dict[str, torch.Tensor]) -> Normalizer:
        """Rebuild a normaliser saved with `state_dict()`."""
        return cls(state["scale"], state["offset"])

    @property
    def dim(self) -> int:
        return int(self.scale.shape[0])

    def normalize(self, v: torch.Tensor) -> torch.Tensor:
        """`(..., D)` raw features to normalised ones."""
        self._check(v)
        return v * self.scale + self.offset

    def unnormalize(self, v: torch.Tensor) -> torch.Tensor:
        """`(..., D)` normalised features back to raw ones."""
        self._check(v)
        return (v - self.offset) / self.scale

    forward = normalize

    def _check(self, v: torch.Tensor) -> None:
        if v.shape[-1:] != self.scale.shape:
            raise ValueError(f"v: expected (..., {self.dim}), got {tuple(v.shape)}")
