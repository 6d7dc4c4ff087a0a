"""The training run's configuration, and the paper's per-task presets."""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Literal

from pst.device import PRECISIONS, Precision
from pst.policies.config import DiffusionConfig, MLPConfig, PolicyConfig, config_from_dict

PolicyType = Literal["mlp", "diffusion"]


@dataclass(frozen=True)
class TrainConfig:
    """One training run of one policy in one problem space."""

    policy: PolicyConfig
    """The network, its normalisation and its optimiser preset."""
    epochs: int
    """Passes over the dataset (PushT: MLP 1200, Diffusion Policy 5010)."""
    batch_size: int
    """Samples per optimiser step (PushT: MLP 1024, Diffusion Policy 256). The last batch of
    an epoch holds the remainder."""
    checkpoint_every: int = 50
    """Epochs between checkpoints; the last epoch always writes one."""
    precision: Precision = "fp32"
    """Forward passes in `fp32`, or under bf16 autocast (`bf16`; `auto`: bf16 where the device
    computes it natively), with fp32 weights and optimiser state either way (`pst.device`)."""

    def __post_init__(self) -> None:
        if not isinstance(self.policy, (MLPConfig, DiffusionConfig)):
            raise ValueError(f"policy: expected MLPConfig or DiffusionConfig, got {type(self.policy).__name__}")
        if self.precision not in PRECISIONS:
            raise ValueError(f"precision: expected one of {', '.join(PRECISIONS)}, got {self.precision!r}")
        for name in ("epochs", "batch_size", "checkpoint_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: expected >= 1, got {getattr(self, name)}")

    def to_dict(self) -> dict:
        """JSON-serialisable; `from_dict` inverts it."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> TrainConfig:
        fields = dict(d)
        fields["policy"] = config_from_dict(fields["policy"])
        return cls(**fields)


# The appendix tables of the paper, per task: (batch, epochs) of the MLP; (horizon, epochs,
# attention dropout) of the Diffusion Policy. Every other value is the policy config's default.
_MLP_PAPER = {"rust-pusht": (1024, 1200), "metaworld-pickplace": (512, 600), "metaworld-assembly": (512, 600)}
_DP_PAPER = {
    "rust-pusht": (16, 5010, 0.01),
    "metaworld-pickplace": (10, 5010, 0.3),
    "metaworld-assembly": (10, 1800, 0.3),
}


def paper_config(policy: PolicyType, env: str) -> TrainConfig:
    """The paper's hyperparameters for `policy` on the task `env` (a `pst.tasks` name)."""
    table = _MLP_PAPER if policy == "mlp" else _DP_PAPER if policy == "diffusion" else None
    if table is None:
        raise ValueError(f"policy: expected 'mlp' or 'diffusion', got {policy!r}")
    if env not in table:
        raise ValueError(f"env: the paper gives no {policy} hyperparameters for {env!r}; known: {', '.join(table)}")
    if policy == "mlp":
        batch, epochs = _MLP_PAPER[env]
        return TrainConfig(policy=MLPConfig(), epochs=epochs, batch_size=batch)
    horizon, epochs, attn_dropout = _DP_PAPER[env]
    return TrainConfig(
        policy=replace(DiffusionConfig(), chunk=horizon, attn_dropout=attn_dropout), epochs=epochs, batch_size=256
    )
