"""Typed, frozen configurations of the policies, with the papers' values as defaults.

Each config holds the network, its normalisation and its optimiser preset, so that one
training loop serves every policy. Defaults are the PushT values of the paper's appendix
(MLP) and of Chi et al.'s low-dimensional transformer Diffusion Policy; the task's profile
overrides what differs (Meta-World: horizon 10, attention dropout 0.3).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Literal, get_args

from pst.policies.normalizer import NormMode

PolicyType = Literal["mlp", "diffusion"]
"""The policy classes: MLP behavioural cloning, and the transformer Diffusion Policy (`POLICIES`)."""
LRSchedule = Literal["constant", "cosine"]
Sampler = Literal["ddpm", "ddim"]
PredictionType = Literal["epsilon", "sample"]


def _check_common(cfg: MLPConfig | DiffusionConfig) -> None:
    if cfg.history < 1:
        raise ValueError(f"history: expected >= 1, got {cfg.history}")
    if cfg.chunk < 1:
        raise ValueError(f"chunk: expected >= 1, got {cfg.chunk}")
    # The executed actions start at chunk index history - 1 (see pst.data.windows).
    if not 1 <= cfg.n_action_steps <= cfg.chunk - cfg.history + 1:
        raise ValueError(
            f"n_action_steps: expected 1..chunk - history + 1 = {cfg.chunk - cfg.history + 1}, got {cfg.n_action_steps}"
        )
    if cfg.lr <= 0:
        raise ValueError(f"lr: expected > 0, got {cfg.lr}")
    if cfg.weight_decay < 0:
        raise ValueError(f"weight_decay: expected >= 0, got {cfg.weight_decay}")
    if cfg.warmup_steps < 0:
        raise ValueError(f"warmup_steps: expected >= 0, got {cfg.warmup_steps}")
    if cfg.cloud_points < 0:
        raise ValueError(f"cloud_points: expected >= 0 (0: no point cloud), got {cfg.cloud_points}")
    if cfg.cloud_points and cfg.cloud_channels < 2:
        raise ValueError(f"cloud_channels: expected >= 2 (coordinates and a mask), got {cfg.cloud_channels}")
    if not cfg.encoder_widths or min(cfg.encoder_widths) < 1 or cfg.encoder_dim < 1:
        raise ValueError(
            f"encoder_widths, encoder_dim: expected sizes >= 1, got {cfg.encoder_widths}, {cfg.encoder_dim}"
        )


@dataclass(frozen=True)
class PointCloudInput:
    """The point-cloud encoder's fields, shared by every policy config."""

    cloud_points: int = 0
    """N, slots per cloud of a point-cloud input (`pst.transforms.point_clouds`); 0: no cloud."""
    cloud_channels: int = 4
    """Values per slot, the mask last."""
    encoder_widths: tuple[int, ...] = (32, 64)
    """The shared per-point MLP of the PointNet encoder (`pst.policies.point_encoder`); sized
    for a 2-core CPU: at 64 points a training step of the default MLP costs 1.4x the state
    MLP's with these widths, 2.3x with (64, 128) -> 128 (docs/BENCHMARKS.md, "Point clouds")."""
    encoder_dim: int = 64
    """The cloud feature per observation step."""


_CLOUD_FIELDS = tuple(f.name for f in fields(PointCloudInput))
"""Left out of a config's dict when it has no cloud, so that the dicts of state-only runs (and
the run directories that store them) stay as they were."""


@dataclass(frozen=True)
class MLPConfig(PointCloudInput):
    """Deterministic MLP behavioural cloning (the paper's appendix, Table "MLP BC")."""

    type: Literal["mlp"] = "mlp"
    hidden_layers: int = 5
    """Number of hidden layers."""
    hidden_dim: int = 512
    """Width of every hidden layer."""
    dropout: float = 0.05
    """Dropout probability after each hidden ReLU."""
    history: int = 1
    """T_X: observation steps the policy sees."""
    chunk: int = 1
    """T_A: action steps it predicts."""
    n_action_steps: int = 1
    """Action steps executed before the policy is asked again."""
    normalization: NormMode = "standard"
    """Inputs and targets to zero mean, unit std, as the paper does."""
    lr: float = 1e-3
    """Adam learning rate."""
    weight_decay: float = 1e-5
    """The paper's L2 regularisation weight, applied as Adam's (coupled) weight decay: the
    gradient of `weight_decay / 2 * ||theta||^2` is added to every parameter's gradient."""
    lr_schedule: LRSchedule = "constant"
    """The paper gives a fixed learning rate."""
    warmup_steps: int = 0
    ema: bool = False
    """The paper evaluates the trained weights themselves."""
    ema_power: float = 0.75
    ema_max_decay: float = 0.9999

    def __post_init__(self) -> None:
        _check_common(self)
        if self.hidden_layers < 1 or self.hidden_dim < 1:
            raise ValueError(f"hidden_layers, hidden_dim: expected >= 1, got {self.hidden_layers}, {self.hidden_dim}")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout: expected in [0, 1), got {self.dropout}")


@dataclass(frozen=True)
class DiffusionConfig(PointCloudInput):
    """Chi et al.'s transformer Diffusion Policy (low-dimensional, observations as condition
    tokens), with their PushT hyperparameters."""

    type: Literal["diffusion"] = "diffusion"
    history: int = 2
    """T_X: observation steps, each one condition token."""
    chunk: int = 16
    """T_A,p: the predicted horizon (Meta-World: 10), from the oldest observation step on."""
    n_action_steps: int = 8
    """T_A,e: the steps executed, from the current step on (chunk entries T_X - 1 ...)."""
    n_layers: int = 8
    """Transformer decoder layers."""
    n_heads: int = 4
    d_model: int = 256
    """Token width; the feed-forward width is 4x this."""
    attn_dropout: float = 0.01
    """Dropout inside the transformer layers (PushT 0.01, Meta-World 0.3)."""
    emb_dropout: float = 0.0
    """Dropout on the token embeddings (Chi et al.: 0)."""
    causal_attn: bool = True
    """Action token k attends to action tokens <= k, and to the time token and observation
    tokens <= k (Chi et al.'s memory mask)."""
    n_cond_layers: int = 0
    """Transformer encoder layers over the condition tokens; 0 = Chi et al.'s MLP encoder."""
    num_train_timesteps: int = 100
    """DDPM diffusion steps in training."""
    num_inference_steps: int = 100
    """Denoising steps at inference (the paper's real robot: DDIM with 16)."""
    sampler: Sampler = "ddpm"
    """The diffusers scheduler used at inference; training always uses the DDPM forward process."""
    beta_schedule: Literal["linear", "squaredcos_cap_v2"] = "squaredcos_cap_v2"
    clip_sample: bool = True
    """Clip the denoised sample to [-1, 1], the range of the min-max normalisation."""
    prediction_type: PredictionType = "epsilon"
    normalization: NormMode = "minmax"
    lr: float = 1e-4
    """AdamW peak learning rate."""
    betas: tuple[float, float] = (0.9, 0.95)
    weight_decay: float = 0.1
    """AdamW weight decay on linear and attention weights only (no biases, LayerNorms,
    positional embeddings)."""
    lr_schedule: LRSchedule = "cosine"
    """Cosine decay after a linear warm-up, stepped per batch."""
    warmup_steps: int = 1000
    """Linear warm-up, in optimiser steps; capped at 10% of the run by the training loop so
    that short runs still reach the peak rate."""
    ema: bool = True
    """Evaluate an exponential moving average of the weights."""
    ema_power: float = 0.75
    """EMA decay after k updates: `1 - (1 + k)^-power`, clamped to `[0, ema_max_decay]`."""
    ema_max_decay: float = 0.9999

    def __post_init__(self) -> None:
        _check_common(self)
        if self.d_model % self.n_heads:
            raise ValueError(f"d_model: expected a multiple of n_heads={self.n_heads}, got {self.d_model}")
        if self.n_layers < 1:
            raise ValueError(f"n_layers: expected >= 1, got {self.n_layers}")
        if self.n_cond_layers < 0:
            raise ValueError(f"n_cond_layers: expected >= 0, got {self.n_cond_layers}")
        for name, allowed in (("sampler", get_args(Sampler)), ("prediction_type", get_args(PredictionType))):
            if getattr(self, name) not in allowed:
                raise ValueError(f"{name}: expected one of {', '.join(allowed)}, got {getattr(self, name)!r}")
        if not 1 <= self.num_inference_steps <= self.num_train_timesteps:
            raise ValueError(
                f"num_inference_steps: expected 1..num_train_timesteps={self.num_train_timesteps}, got {self.num_inference_steps}"
            )


PolicyConfig = MLPConfig | DiffusionConfig


@dataclass(frozen=True)
class PolicyClass:
    """One policy class of `POLICIES`: its config, its network and its name in reports."""

    config: type[MLPConfig] | type[DiffusionConfig]
    network: str
    """`module:class` of its `pst.policies.PolicyNetwork`, imported on first use (`make_policy`):
    diffusers takes seconds to import, which an MLP checkpoint never needs."""
    label: str
    """Its short name in tables and figures."""


POLICIES: dict[PolicyType, PolicyClass] = {
    "mlp": PolicyClass(MLPConfig, "pst.policies.mlp:MLPPolicy", "MLP"),
    "diffusion": PolicyClass(DiffusionConfig, "pst.policies.diffusion:DiffusionPolicy", "DP"),
}
"""The one registry of policy classes, keyed by `PolicyType` (each config's `type`), in the
order tables and figures list them."""


def config_to_dict(config: PolicyConfig) -> dict:
    """A JSON-serialisable dict; `config_from_dict` inverts it."""
    d = asdict(config)
    if not config.cloud_points:
        for name in _CLOUD_FIELDS:
            del d[name]
    return d


def config_from_dict(d: dict) -> PolicyConfig:
    """The config that `config_to_dict` wrote (the `type` key picks the class)."""
    kind = d.get("type")
    if kind not in POLICIES:
        raise ValueError(f"config: unknown policy type {kind!r}; expected one of {', '.join(POLICIES)}")
    values = dict(d)
    for name in ("betas", "encoder_widths"):
        if name in values:
            values[name] = tuple(values[name])
    return POLICIES[kind].config(**values)
