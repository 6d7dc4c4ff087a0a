"""`metaworld-pickplace` and `metaworld-assembly` as pipeline tasks.

Lengths are metres, angles radians. Initial states are the object poses the envs' reset option
takes: PickPlace `(x, y)` the cube's centre, Assembly `(x, y, yaw)` the handle's centre and the
tool's yaw (see pst.envs.metaworld). ID starts are uniform in the ID rectangle (Assembly: yaw
uniform in [0, 2π)), OOD starts uniform in the OOD rectangle minus the ID one. Starts the env
refuses are redrawn: beyond the arm's reach (the OOD rectangles' back corners), and for Assembly
the tool overlapping the peg or the ring over the table's front edge (docs/METAWORLD.md).

`ood_distance` is the largest normalised outward excess over the four sides of the ID
rectangle: for a start below the ID rectangle's low x edge it is
`(id_low_x - x) / (id_low_x - ood_low_x)`, likewise for the other sides; 0 inside the ID
rectangle, 1 on the OOD rectangle's edge (a Chebyshev distance scaled per side).
"""

from __future__ import annotations

import abc
import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from pst.data.dataset import Layout
from pst.data.episode import Episode
from pst.tasks.base import DEMO_TAIL, BatchEnv, batched_expert_episodes
from pst.tasks.regions import RectangleRegionsTask
from pst.tasks.spec import QUICK, PaperRecipe, QuickProfile, SpaceTemplate, TaskSpec

if TYPE_CHECKING:
    from pst.transforms.problem_space import Frame


def _space(frame: Frame) -> SpaceTemplate:
    """Both tasks' problem spaces: SE(3) with delta-position actions (the env's units: 1 moves
    the hand's target 1 cm) and the gripper passed through; rot6d orientation features
    (continuous over the tool's yaw)."""
    return SpaceTemplate(dim=3, frame=frame, action="delta", rotation="rot6d", action_extra_names=("gripper",))


class _MetaWorldTask(RectangleRegionsTask):
    """What the two tasks share; subclasses name the env module and the task's numbers."""

    @abc.abstractmethod
    def _env_cls(self) -> type:
        """The gymnasium env class (picklable, made anew in each worker)."""

    @abc.abstractmethod
    def _expert(self):
        """The batched scripted expert: `Observation (N, ...)` -> actions `(N, D_a)`."""

    def params(self) -> dict:
        return {
            **super().params(),
            "id_rectangle": [self.id_low.tolist(), self.id_high.tolist()],
            "ood_rectangle": [self.ood_low.tolist(), self.ood_high.tolist()],
            "demo_tail": DEMO_TAIL,
        }

    def make_batch_env(self, inits: np.ndarray) -> BatchEnv:
        """One env per row of `inits` in worker processes (pst.envs.process_pool), reset to it."""
        from pst.envs.process_pool import ProcessBatchEnv

        inits = self._check_inits(inits)
        return ProcessBatchEnv(self._env_cls(), [{"object_pose": tuple(map(float, p))} for p in inits])

    def collect_demos(self, n: int, seed: int) -> list[Episode]:
        """`n` expert episodes (`expert_episodes`) from `sample_initial_states("id", n, seed)`."""
        return self.expert_episodes(self.sample_initial_states("id", n, seed), seed)

    def expert_episodes(self, inits: np.ndarray, seed: int) -> list[Episode]:
        """One expert episode per start of `inits (n, D_init)`, stepped together across
        processes (`pst.tasks.base.batched_expert_episodes`). The expert is deterministic;
        `seed` is recorded."""
        return batched_expert_episodes(self, self._expert(), self._check_inits(inits), seed)


def _diffusion_profile(epochs: int) -> QuickProfile:
    """The CPU recipe that learns on PushT (`QUICK`) at PushT's optimiser-step budget (~10,800
    steps, so `epochs` follows from the task's demonstrated steps at batch 128), with the paper's
    Meta-World chunk (T_A,p = 10; T_A,e = 8 as on PushT). Fixed by that rule before any
    Meta-World DP was trained, as aloha-pusht's was."""
    return dataclasses.replace(QUICK["diffusion"], epochs=epochs, policy={**QUICK["diffusion"].policy, "chunk": 10})


class PickPlaceTask(_MetaWorldTask):
    """`metaworld-pickplace`: bring the cube to the fixed goal 20 cm above the table."""

    name = "metaworld-pickplace"
    layout = Layout(
        pose="SE3",
        entities=("cube",),
        targets=("goal",),
        extras=("gripper",),
        actions=("dx", "dy", "dz", "gripper"),
        init=("x", "y"),
        dt=0.0125,
    )

    def __init__(self) -> None:
        from pst.envs.metaworld import pickplace

        self._mod = pickplace
        self.spec = TaskSpec(
            horizon=pickplace.HORIZON,
            n_demos=100,
            n_eval_id=100,
            n_eval_ood=450,
            default_lam=0.1,
            # The reward is minus the cube's distance to the goal (m): 10% of Meta-World's 7 cm
            # success radius.
            margin=0.1 * pickplace.SUCCESS_RADIUS,
            # The hand keeps Meta-World's fixed orientation: the frame is its position.
            space=_space("translation"),
            paper={
                "mlp": PaperRecipe(epochs=600, batch_size=512, seeds=8),
                "diffusion": PaperRecipe(
                    epochs=5010, batch_size=256, seeds=5, policy={"chunk": 10, "attn_dropout": 0.3}
                ),
            },
            # 100 demonstrations are 7,775 steps, 61 steps an epoch at batch 128: 177 epochs.
            quick={"diffusion": _diffusion_profile(epochs=177)},
        )
        self.id_low, self.id_high = pickplace.ID_LOW, pickplace.ID_HIGH
        self.ood_low, self.ood_high = pickplace.OOD_LOW, pickplace.OOD_HIGH

    def params(self) -> dict:
        return {**super().params(), "goal": self._mod.GOAL.tolist(), "success_distance": self._mod.SUCCESS_RADIUS}

    def _feasible(self, inits: np.ndarray) -> np.ndarray:
        return self._mod.within_reach(inits)

    def _env_cls(self):
        return self._mod.MetaWorldPickPlaceEnv

    def _expert(self):
        from pst.envs.metaworld.experts import pickplace_expert

        return pickplace_expert


class AssemblyTask(_MetaWorldTask):
    """`metaworld-assembly`: pick the tool up by its handle and drop the ring over the peg."""

    name = "metaworld-assembly"
    layout = Layout(
        pose="SE3",
        entities=("tool",),
        targets=("peg",),
        extras=("gripper",),
        actions=("dx", "dy", "dz", "yaw", "gripper"),
        init=("x", "y", "yaw"),
        dt=0.0125,
    )

    def __init__(self) -> None:
        from pst.envs.metaworld import assembly

        self._mod = assembly
        self.spec = TaskSpec(
            horizon=assembly.HORIZON,
            n_demos=200,
            n_eval_id=100,
            n_eval_ood=450,
            default_lam=0.2,
            # The tool must be turned: the frame follows the hand's heading about world z.
            space=_space("yaw"),
            paper={
                "mlp": PaperRecipe(epochs=600, batch_size=512, seeds=8),
                "diffusion": PaperRecipe(
                    epochs=1800, batch_size=256, seeds=5, policy={"chunk": 10, "attn_dropout": 0.3}
                ),
            },
            quick={
                # 200 demonstrations of ~150 steps are 30 k samples, 4x PickPlace's: 60 epochs took
                # 2 s each on 2 cores (2 min per training, ~27 min for the job). 30 epochs are still
                # 3600 optimiser steps, twice what the quick profile gives PickPlace (1860).
                "mlp": QuickProfile(epochs=30, batch_size=256, seeds=3),
                # 30,457 demonstrated steps, 238 steps an epoch at batch 128: 45 epochs.
                "diffusion": _diffusion_profile(epochs=45),
            },
            # The reward is a score, 10 on success and below it a shaped 0-8: 10% of the rise to
            # success (a difference of 1 is an eighth of the shaped part's range).
            margin=0.1 * assembly.SUCCESS_REWARD,
        )
        self.id_low, self.id_high = assembly.ID_LOW, assembly.ID_HIGH
        self.ood_low, self.ood_high = assembly.OOD_LOW, assembly.OOD_HIGH

    def params(self) -> dict:
        return {**super().params(), "peg_top": self._mod.PEG_TOP.tolist(), "yaw_rate": self._mod.YAW_RATE}

    def _feasible(self, inits: np.ndarray) -> np.ndarray:
        return self._mod.valid_start(inits)

    def _env_cls(self):
        return self._mod.MetaWorldAssemblyEnv

    def _expert(self):
        from pst.envs.metaworld.experts import assembly_expert

        return assembly_expert
