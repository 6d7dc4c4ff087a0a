"""The training run's configuration, and the one place a profile's recipe becomes one: the
paper's from a task's `PaperRecipe` (`paper_config`), the quick one from its `QuickProfile`
(`recipe`)."""

from __future__ import annotations

import dataclasses
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Literal, get_args

from pst.device import PRECISIONS, Precision
from pst.policies.config import POLICIES, PolicyConfig, PolicyType, config_from_dict, config_to_dict

if TYPE_CHECKING:
    from pst.tasks.base import Task

Profile = Literal["default", "paper"]
"""`default`: the quick profile (the task's `TaskSpec.quick`, else `pst.tasks.spec.QUICK`);
`paper`: the paper's recipe (`TaskSpec.paper`)."""
PROFILES: tuple[Profile, ...] = get_args(Profile)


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
        configs = tuple(p.config for p in POLICIES.values())
        if not isinstance(self.policy, configs):
            names = " or ".join(c.__name__ for c in configs)
            raise ValueError(f"policy: expected {names}, got {type(self.policy).__name__}")
        if self.precision not in PRECISIONS:
            raise ValueError(f"precision: expected one of {', '.join(PRECISIONS)}, got {self.precision!r}")
        for name in ("epochs", "batch_size", "checkpoint_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: expected >= 1, got {getattr(self, name)}")

    def to_dict(self) -> dict:
        """JSON-serialisable; `from_dict` inverts it."""
        return {**asdict(self), "policy": config_to_dict(self.policy)}

    @classmethod
    def from_dict(cls, d: dict) -> TrainConfig:
        fields = dict(d)
        fields["policy"] = config_from_dict(fields["policy"])
        return cls(**fields)


def paper_config(policy: PolicyType, task: Task) -> TrainConfig:
    """The paper's hyperparameters for `policy` on `task`: the task's recipe
    (`TaskSpec.paper`) over the policy config's defaults."""
    if policy not in POLICIES:
        raise ValueError(f"policy: expected one of {', '.join(POLICIES)}, got {policy!r}")
    if policy not in task.spec.paper:
        raise ValueError(f"policy: the paper gives no {policy} hyperparameters for {task.name}")
    recipe = task.spec.paper[policy]
    return TrainConfig(
        policy=config_from_dict({"type": policy, **recipe.policy}), epochs=recipe.epochs, batch_size=recipe.batch_size
    )


@dataclass(frozen=True)
class Recipe:
    """What a profile gives one policy class on one task: the training and the run's sizes."""

    train: TrainConfig
    seeds: int
    """Training seeds per space (seeds 0..seeds-1)."""
    demos: int
    eval_id: int
    eval_ood: int
    workers: int
    """Trainings at once on a CPU."""


def recipe(policy: PolicyType, task: Task, profile: Profile, base: TrainConfig | None = None) -> Recipe:
    """`profile`'s recipe of `policy` on `task`, starting from `base` (default: `paper_config`;
    for a recorded dataset, which the paper has no recipe for, the policy config's defaults).
    The `paper` profile keeps `base` and takes the paper's seeds and the task's sizes; `default`
    applies the task's quick profile of `policy` (`TaskSpec.quick`, else `QUICK`)."""
    from pst.tasks.recorded import RecordedTask
    from pst.tasks.spec import QUICK

    if profile not in PROFILES:
        raise ValueError(f"profile: expected one of {', '.join(PROFILES)}, got {profile!r}")
    spec = task.spec
    if base is None and isinstance(task, RecordedTask):
        if profile == "paper":
            raise ValueError(f"profile: the paper has no recipe for {task.name!r} (a recorded dataset); use 'default'")
        # The profile below sets the epochs and batch size; the network is the policy config's default.
        base = TrainConfig(policy=config_from_dict({"type": policy}), epochs=1, batch_size=1)
    train = base if base is not None else paper_config(policy, task)
    if train.policy.type != policy:
        raise ValueError(f"base: a {train.policy.type} configuration, but policy is {policy!r}")
    if profile == "paper":
        return Recipe(train, spec.paper[policy].seeds, spec.n_demos, spec.n_eval_id, spec.n_eval_ood, workers=1)
    quick = spec.quick.get(policy, QUICK[policy])
    train = dataclasses.replace(
        train,
        epochs=quick.epochs,
        batch_size=quick.batch_size,
        precision=quick.precision,
        checkpoint_every=quick.checkpoint_every or train.checkpoint_every,
        policy=dataclasses.replace(train.policy, **quick.policy),
    )
    return Recipe(
        train,
        quick.seeds,
        quick.demos or spec.n_demos,
        quick.eval_id or spec.n_eval_id,
        quick.eval_ood or spec.n_eval_ood,
        quick.workers,
    )
