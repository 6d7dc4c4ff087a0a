"""Policy networks behind one interface (`PolicyNetwork`), chosen by their config through `make_policy`."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from pst.policies.base import Batch, PolicyNetwork
from pst.policies.config import (
    DiffusionConfig,
    LRSchedule,
    MLPConfig,
    PolicyConfig,
    config_from_dict,
    config_to_dict,
)
from pst.policies.mlp import MLPPolicy
from pst.policies.normalizer import Normalizer, NormMode

if TYPE_CHECKING:
    from pst.policies.diffusion import DiffusionPolicy


def _diffusion_policy() -> type[PolicyNetwork]:
    # Imported on first use: diffusers takes seconds to import, which an MLP checkpoint
    # (pst.deploy, Agent) never needs.
    from pst.policies.diffusion import DiffusionPolicy

    return DiffusionPolicy


_POLICIES: dict[type, Callable[[], type[PolicyNetwork]]] = {
    MLPConfig: lambda: MLPPolicy,
    DiffusionConfig: _diffusion_policy,
}


def make_policy(config: PolicyConfig, d_in: int, d_out: int) -> PolicyNetwork:
    """The policy that `config` describes, for `D_in` input and `D_out` action features."""
    if type(config) not in _POLICIES:
        raise ValueError(
            f"config: expected one of {', '.join(c.__name__ for c in _POLICIES)}, got {type(config).__name__}"
        )
    return _POLICIES[type(config)]()(config, d_in, d_out)


def __getattr__(name: str) -> Any:
    """`pst.policies.DiffusionPolicy`, imported when first asked for."""
    if name == "DiffusionPolicy":
        return _diffusion_policy()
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
