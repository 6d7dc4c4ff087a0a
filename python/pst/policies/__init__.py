"""Policy networks behind one interface (`PolicyNetwork`), chosen by their config through `make_policy`."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from pst.policies.base import Batch, PolicyNetwork
from pst.policies.config import (
    POLICIES,
    DiffusionConfig,
    LRSchedule,
    MLPConfig,
    PolicyClass,
    PolicyConfig,
    config_from_dict,
    config_to_dict,
)
from pst.policies.mlp import MLPPolicy
from pst.policies.normalizer import Normalizer, NormMode

if TYPE_CHECKING:
    from pst.policies.diffusion import DiffusionPolicy


def make_policy(config: PolicyConfig, d_in: int, d_out: int) -> PolicyNetwork:
    """The policy that `config` describes, for `D_in` input and `D_out` action features."""
    entry = next((p for p in POLICIES.values() if type(config) is p.config), None)
    if entry is None:
        raise ValueError(
            f"config: expected one of {', '.join(p.config.__name__ for p in POLICIES.values())}, got {type(config).__name__}"
        )
    return _network(entry)(config, d_in, d_out)


def _network(entry: PolicyClass) -> Callable[[PolicyConfig, int, int], PolicyNetwork]:
    module, _, name = entry.network.partition(":")
    return getattr(importlib.import_module(module), name)


def __getattr__(name: str) -> Any:
    """`pst.policies.DiffusionPolicy`, imported when first asked for."""
    if name == "DiffusionPolicy":
        return _network(POLICIES["diffusion"])
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "Batch",
    "DiffusionConfig",
    "DiffusionPolicy",
    "LRSchedule",
    "MLPConfig",
    "MLPPolicy",
    "NormMode",
    "Normalizer",
    "PolicyConfig",
    "PolicyNetwork",
    "config_from_dict",
    "config_to_dict",
    "make_policy",
]
