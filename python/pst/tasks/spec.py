"""What a task declares: its sizes, T2's λ, the template of its problem spaces, and how each
policy class trains on it (the paper's hyperparameters and the quick profile's).

Plain data, no torch: `pst.train.paper_config` and `pst.run.config.make_run_config` turn a
task's recipes into training configurations.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from pst.device import Precision
    from pst.policies.config import PolicyType
    from pst.transforms.problem_space import ActionKind, Dim, Frame, Rotation


@dataclass(frozen=True)
class SpaceTemplate:
    """What every problem space of a task shares (`pst.transforms.ProblemSpace`'s fields of the
    same names). `Task.problem_space` adds the kind, λ, `T_X` and `T_A`, and the entity, target
    and extra names of the task's layout."""

    dim: Dim
    """2 for SE(2), 3 for SE(3)."""
    frame: Frame
    """The part of the EE pose that defines T1's and T2's frame (`translation` for a point mass)."""
    action: ActionKind
    """How the EE command reads: `absolute`, `delta` or `velocity`."""
    rotation: Rotation = "sincos"
    """How orientations become features (`sincos` in SE(2); `quat` or `rot6d` in SE(3))."""
    action_extra_names: tuple[str, ...] = ()
    """The pass-through action scalars after the EE command, e.g. `("gripper",)`."""


@dataclass(frozen=True)
class PaperRecipe:
    """The paper's training of one policy class on one task (its appendix tables); every value
    not named here is the policy config's default."""

    epochs: int
    batch_size: int
    seeds: int
    """Training seeds per problem space."""
    policy: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    """Fields of the policy config that differ from its defaults, e.g. the Diffusion Policy's
    prediction horizon `chunk`."""

    def __post_init__(self) -> None:
        _check_counts(self, ("epochs", "batch_size", "seeds"))


@dataclass(frozen=True)
class QuickProfile:
    """The `default` profile of one policy class: small enough for a 2-core CPU, large enough to
    show the effect. Every value not named here is the paper's (`PaperRecipe`)."""

    epochs: int
    batch_size: int
    seeds: int
    demos: int | None = None
    """Demonstrations; None: the task's paper count (`TaskSpec.n_demos`)."""
    eval_id: int | None = None
    """ID evaluation starts; None: the task's paper count (so for `eval_ood`)."""
    eval_ood: int | None = None
    policy: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    """Fields of the policy config that differ from the paper's, e.g. a smaller network."""
    precision: Precision = "fp32"
    """`TrainConfig.precision` of the profile."""
    checkpoint_every: int | None = None
    """Epochs between checkpoints; None: the paper configuration's."""
    workers: int = 1
    """Trainings run at once on a CPU, each in a process of `cores // workers` torch threads."""

    def __post_init__(self) -> None:
        _check_counts(self, ("epochs", "batch_size", "seeds", "workers"))
        _check_counts(self, ("demos", "eval_id", "eval_ood", "checkpoint_every"), optional=True)


@dataclass(frozen=True)
class TaskSpec:
    """Everything declarative about a task: read by the pipeline, the CLIs and `paper_config`."""

    horizon: int
    """Env steps per evaluation episode."""
    n_demos: int
    """Expert demonstrations of the paper's experiments."""
    n_eval_id: int
    """In-distribution evaluation starts of the paper's experiments."""
    n_eval_ood: int
    """Out-of-distribution evaluation starts of the paper's experiments."""
    default_lam: float
    """T2's λ, in the task's length unit (the paper's value)."""
    space: SpaceTemplate
    """What the task's problem spaces P, T1 and T2 share."""
    paper: Mapping[PolicyType, PaperRecipe]
    """The paper's training of each policy class on the task."""
    quick: Mapping[PolicyType, QuickProfile] = dataclasses.field(default_factory=dict)
    """The task's own `default` profile of a policy class, in place of the policy's generic one
    (`QUICK`)."""
    margin: float | None = None
    """δ of the claims (`pst.eval.claims`): the difference of mean final rewards that counts in
    practice, in the reward's unit. Each task sets it to 10% of what it calls success (its success
    radius where the reward is minus a distance, the reward's rise to success where it is a
    score) and says so beside it; None where pst has no simulator to evaluate on."""

    def __post_init__(self) -> None:
        _check_counts(self, ("horizon", "n_demos", "n_eval_id", "n_eval_ood"))
        margin = self.margin
        if margin is not None and (not isinstance(margin, float) or not math.isfinite(margin) or margin <= 0):
            raise ValueError(f"margin: expected None or a finite float > 0 in the reward's unit, got {margin!r}")
        lam = self.default_lam
        if not isinstance(lam, float) or not math.isfinite(lam) or lam <= 0:
            raise ValueError(f"default_lam: expected a finite float > 0 in the task's length unit, got {lam!r}")
        if not isinstance(self.space, SpaceTemplate):
            raise ValueError(f"space: expected a SpaceTemplate, got {type(self.space).__name__}")
        for name, kind in (("paper", PaperRecipe), ("quick", QuickProfile)):
            bad = [k for k, v in getattr(self, name).items() if not isinstance(v, kind)]
            if bad:
                raise ValueError(f"{name}: expected a {kind.__name__} per policy class, got others for {bad}")


def _check_counts(obj: object, names: tuple[str, ...], *, optional: bool = False) -> None:
    """ValueError naming the first of `names` that is not an int >= 1 (or None, if `optional`)."""
    for name in names:
        value = getattr(obj, name)
        if optional and value is None:
            continue
        if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
            raise ValueError(f"{name}: expected an int >= 1, got {value!r}")


QUICK: dict[PolicyType, QuickProfile] = {
    "mlp": QuickProfile(epochs=60, batch_size=256, seeds=3),
    # The paper's 9 M-parameter transformer at lr 1e-4 with noise prediction learns nothing in
    # the few thousand optimiser steps a 2-core CPU affords (docs/RESULTS.md, "The Diffusion Policy
    # on a CPU"); this profile is the measured recipe that does. What differs from the paper:
    "diffusion": QuickProfile(
        # 120 epochs (10,800 steps): at 80, T2's ID success was 0.77 +- 0.12 and still rising.
        epochs=120,
        batch_size=128,
        seeds=3,
        checkpoint_every=10,
        # This small transformer's matrix products are too small to keep two threads busy, and a
        # two-thread step stalls whenever anything else takes a core: two one-thread trainings
        # at once do more work (docs/BENCHMARKS.md, Training). Three: the 9 trainings of a run are
        # then 3 rounds that keep both cores busy, where two at once leave the ninth alone on one.
        workers=3,
        policy={
            "n_layers": 4,
            "d_model": 64,
            # A transformer encoder over the condition tokens (Chi et al.'s own option), in place
            # of their per-token MLP: the observation reaches the decoder from the first steps.
            "n_cond_layers": 2,
            # Regress the clean chunk, not the noise, at a 10x learning rate: what learns in a few
            # thousand steps (noise prediction at lr 1e-4 stays flat).
            "prediction_type": "sample",
            "lr": 1e-3,
            "weight_decay": 1e-3,
            "warmup_steps": 200,
            # Dropout 0.01: drawing its random masks is slow on a CPU, for a regulariser this small.
            "attn_dropout": 0.0,
            "sampler": "ddim",
            "num_inference_steps": 8,
        },
    ),
}
"""The `default` profile of each policy class, for a task that names none of its own (`TaskSpec.quick`)."""
