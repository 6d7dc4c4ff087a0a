"""The one interface every policy network implements (LeRobot-like), in normalised space.

A policy network never sees world-frame data nor raw features: the training loop hands it
normalised problem-space inputs and targets, and the `Agent` wraps it with the normaliser
and the problem space to act in the world (as a `pst.eval.rollout.Policy`).
"""

from __future__ import annotations

import abc

import torch
from torch import nn

Batch = dict[str, torch.Tensor]
"""`x (B, D_in)` normalised inputs, `y (B, T_A, D_out)` normalised targets."""


class PolicyNetwork(nn.Module, abc.ABC):
    """A network from `(B, D_in)` inputs to `(B, T_A, D_out)` action chunks."""

    def __init__(self, d_in: int, d_out: int, history: int, chunk: int):
        super().__init__()
        if d_in < 1 or d_out < 1:
            raise ValueError(f"d_in, d_out: expected >= 1, got {d_in}, {d_out}")
        self.d_in = d_in
        self.d_out = d_out
        self.history = history
        self.chunk = chunk

    @abc.abstractmethod
    def forward(self, batch: Batch) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """The training loss (a scalar) and detached diagnostics for logging."""

    @abc.abstractmethod
    def predict_action_chunk(self, x: torch.Tensor, *, generator: torch.Generator | None = None) -> torch.Tensor:
        """`(B, D_in)` normalised inputs to `(B, T_A, D_out)` normalised actions.
        `generator` drives any sampling noise (diffusion), so that evaluation is seeded."""

    @abc.abstractmethod
    def make_optimizer(self) -> torch.optim.Optimizer:
        """The optimiser preset of the policy's config, over its parameters."""

    def check_batch(self, batch: Batch) -> tuple[torch.Tensor, torch.Tensor]:
        """`batch["x"]`, `batch["y"]` after checking their shapes."""
        x, y = batch["x"], batch["y"]
        self.check_x(x)
        if y.ndim != 3 or y.shape[1:] != (self.chunk, self.d_out) or y.shape[0] != x.shape[0]:
            raise ValueError(f"batch['y']: expected ({x.shape[0]}, {self.chunk}, {self.d_out}), got {tuple(y.shape)}")
        return x, y

    def check_x(self, x: torch.Tensor) -> None:
        if x.ndim != 2 or x.shape[1] != self.d_in:
            raise ValueError(f"x: expected (B, {self.d_in}), got {tuple(x.shape)}")
