"""The training run's configuration, and the paper's from a task's recipe."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Literal, get_args

from pst.device import PRECISIONS, Precision
from pst.policies.config import DiffusionConfig, MLPConfig, PolicyConfig, config_from_dict

if TYPE_CHECKING:
    from pst.tasks.base import Task

PolicyType = Literal["mlp", "diffusion"]
"""The policy classes: MLP behavioural cloning, and the transformer Diffusion Policy."""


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


def paper_config(policy: PolicyType, task: Task) -> TrainConfig:
    """The paper's hyperparameters for `policy` on `task`: the task's recipe
    (`TaskSpec.paper`) over the policy config's defaults."""
    if policy not in get_args(PolicyType):
        raise ValueError(f"policy: expected one of {', '.join(get_args(PolicyType))}, got {policy!r}")
    if policy not in task.spec.paper:
        raise ValueError(f"policy: the paper gives no {policy} hyperparameters for {task.name}")
    recipe = task.spec.paper[policy]
    return TrainConfig(
        policy=config_from_dict({"type": policy, **recipe.policy}), epochs=recipe.epochs, batch_size=recipe.batch_size
    )
