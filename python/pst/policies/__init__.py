"""Policy networks behind one interface (`PolicyNetwork`), chosen by their config through `make_policy`."""

from __future__ import annotations

from pst.policies.base import Batch, PolicyNetwork
from pst.policies.config import (
    DiffusionConfig,
    LRSchedule,
    MLPConfig,
    PolicyConfig,
    config_from_dict,
    config_to_dict,
)
from pst.policies.diffusion import DiffusionPolicy
from pst.policies.mlp import MLPPolicy
from pst.policies.normalizer import Normalizer, NormMode

_POLICIES: dict[type, type[PolicyNetwork]] = {MLPConfig: MLPPolicy, DiffusionConfig: DiffusionPolicy}


def make_policy(config: PolicyConfig, d_in: int, d_out: int) -> PolicyNetwork:
    """The policy that `config` describes, for `D_in` input and `D_out` action features."""
    if type(config) not in _POLICIES:
        raise ValueError(
            f"config: expected one of {', '.join(c.__name__ for c in _POLICIES)}, got {type(config).__name__}"
        )
    return _POLICIES[type(config)](config, d_in, d_out)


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
