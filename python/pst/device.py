"""Where and at what precision the networks run: one place for training and inference.

`precision="bf16"` runs the forward pass under `torch.autocast` with bfloat16 (matrix
products and attention in bf16, reductions and normalisation in fp32) while the weights, the
gradients' accumulation in the optimiser and its state stay fp32. `auto` picks bf16 where the
hardware computes it natively (CUDA with bf16 support; on the CPU, oneDNN's bf16 path, i.e.
AVX-512 BF16 or AMX), else fp32.
"""

from __future__ import annotations

import contextlib
from typing import Literal, get_args

import torch

Precision = Literal["auto", "fp32", "bf16"]
PRECISIONS: tuple[Precision, ...] = get_args(Precision)


def resolve_device(device: str | torch.device) -> torch.device:
    """`auto` is CUDA when available, else the CPU; a CUDA device that is absent is refused."""
    if str(device) == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError) as e:
        raise ValueError(f"device: expected auto, cpu, cuda or cuda:N, got {device!r}") from e
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device: {device!r} requested but CUDA is not available")
    return dev


def bf16_native(device: torch.device) -> bool:
    """Whether `device` computes bf16 matrix products in hardware."""
    if device.type == "cuda":
        return torch.cuda.is_bf16_supported()
    if device.type == "cpu":
        return bool(torch.backends.mkldnn.is_available() and torch.ops.mkldnn._is_mkldnn_bf16_supported())
    return False


def resolve_precision(precision: str, device: torch.device) -> Literal["fp32", "bf16"]:
    """`fp32` or `bf16` for `precision` on `device` (see the module docstring for `auto`)."""
    if precision not in PRECISIONS:
        raise ValueError(f"precision: expected one of {', '.join(PRECISIONS)}, got {precision!r}")
    if precision == "auto":
        return "bf16" if bf16_native(device) else "fp32"
    return precision  # type: ignore[return-value]


def autocast(device: torch.device, precision: Literal["fp32", "bf16"]) -> contextlib.AbstractContextManager:
    """The autocast region of a forward pass at a resolved `precision` (a no-op for fp32)."""
    if precision == "fp32":
        return contextlib.nullcontext()
    return torch.autocast(device.type, dtype=torch.bfloat16)
