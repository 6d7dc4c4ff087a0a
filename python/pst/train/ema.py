"""Exponential moving average of a model's weights (Chi et al.'s `EMAModel` schedule)."""

from __future__ import annotations

import copy

import torch
from torch import nn


class EMA:
    """Keeps `averaged`, a copy of the model whose parameters trail the trained ones.

    The update that follows `k` earlier ones uses the decay `1 - k^-power`, clamped to
    `[0, max_decay]` (0 for the first two updates, which copy the weights); buffers are
    copied, not averaged.
    """

    def __init__(self, model: nn.Module, power: float, max_decay: float):
        if not (power > 0 and 0 <= max_decay < 1):
            raise ValueError(f"power, max_decay: expected power > 0 and max_decay in [0, 1), got {power}, {max_decay}")
        self.averaged = copy.deepcopy(model).eval().requires_grad_(False)
        self.power = power
        self.max_decay = max_decay
        self.updates = 0

    def decay(self) -> float:
        """The decay the next update uses."""
        step = self.updates - 1
        if step <= 0:
            return 0.0
        return min(1.0 - (1.0 + step) ** -self.power, self.max_decay)

    @torch.no_grad()
    def update(self, model: nn.Module) -> None:
        d = self.decay()
        # `ema_p.mul_(d).add_(p, alpha=1 - d)` in one call over all tensors instead of a Python
        # loop over them; bit-identical to that loop on float32 weights (tests/train/test_ema.py).
        averaged: list[torch.Tensor] = list(self.averaged.parameters())
        trained = [p.detach() for p in model.parameters()]
        torch._foreach_mul_(averaged, d)
        torch._foreach_add_(averaged, trained, alpha=1.0 - d)
        for ema_b, b in zip(self.averaged.buffers(), model.buffers()):
            ema_b.copy_(b)
        self.updates += 1

    def state_dict(self) -> dict:
        return {"model": self.averaged.state_dict(), "updates": self.updates}

    def load_state_dict(self, state: dict) -> None:
        self.averaged.load_state_dict(state["model"])
        self.updates = int(state["updates"])
