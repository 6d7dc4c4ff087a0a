"""Where and at what precision the networks run: one place for training and inference.

`precision="bf16"` runs the forward pass under `torch.autocast` with bfloat16 (matrix
products and attention in bf16, reductions and normalisation in fp32) while the weights, the
gradients' accumulation in the optimiser and its state stay fp32. `auto` picks bf16 where the
hardware computes it natively (CUDA with bf16 support; on the CPU, oneDNN's bf16 path, i.e.
AVX-512 BF16 or AMX), else fp32.
"""

from __future__ import annotations

import contextlib
import functools
import os
import platform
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


# The instruction sets that decide how fast a CPU trains, widest first: the same training is
# about twice as slow with AVX2 alone as with AVX-512, and bf16 autocast pays only with AMX or
# AVX-512 BF16 (`bf16_native`).
_ISA_FLAGS = (("amx_bf16", "AMX-BF16"), ("avx512_bf16", "AVX-512-BF16"), ("avx512f", "AVX-512"), ("avx2", "AVX2"))


@functools.cache
def cpu_info() -> dict[str, str | int | list[str]]:
    """The CPU a run or a timing came from: `model` (its name), `isa` (the widest of AMX-BF16,
    AVX-512-BF16, AVX-512, AVX2, or `none`), `flags` (which of those it has), `cores` (logical
    CPUs this process may use) and `torch_capability` (the kernels torch dispatches to).

    Read from /proc/cpuinfo on Linux; elsewhere the model is `platform.processor()` and the
    flags are unknown (an empty list, `isa` `unknown`)."""
    fields: dict[str, str] = {}
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                key, _, value = line.partition(":")
                fields.setdefault(key.strip(), value.strip())  # the first CPU's
    except OSError:
        pass
    model = fields.get("model name") or platform.processor() or "unknown"
    flags = set(fields["flags"].split()) if "flags" in fields else None
    have = [name for flag, name in _ISA_FLAGS if flags is not None and flag in flags]
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    return {
        "model": model,
        "isa": have[0] if have else ("none" if flags is not None else "unknown"),
        "flags": have,
        "cores": cores,
        "torch_capability": torch.backends.cpu.get_cpu_capability(),
    }


def cpu_summary() -> str:
    """`cpu_info` in one line, as runs record it beside their timings: `AMD EPYC, AVX2, 2 cores`."""
    info = cpu_info()
    return f"{info['model']}, {info['isa']}, {info['cores']} cores"
