"""The task of a dataset: what `train.py --data FILE.mcap` trains on.

A dataset whose `task` names a registered task (a teleoperated PushT dataset names
`rust-pusht`) is that task's, and must have its layout. Any other dataset (imported from a ROS 2
bag or a LeRobot folder, recorded on a real robot) becomes a `RecordedTask`: its layout decides
the problem spaces, its demonstrations T2's λ, and nothing can be evaluated, since pst has no
simulator of it.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

import numpy as np

from pst.data.dataset import Dataset, Layout, read_dataset
from pst.data.episode import Episode
from pst.tasks.base import Task
from pst.tasks.spec import SpaceTemplate, TaskSpec

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from pst.envs.splits import Split
    from pst.tasks.base import BatchEnv

# The EE commands a layout's action names can start with, per pose group: (names, frame).
_COMMANDS = {
    "SE2": ((("x", "y", "theta"), "full"), (("x", "y"), "translation")),
    "SE3": (
        (("x", "y", "z", "qw", "qx", "qy", "qz"), "full"),
        (("x", "y", "z", "yaw"), "yaw"),
        (("x", "y", "z"), "translation"),
    ),
}


def space_template(layout: Layout) -> SpaceTemplate:
    """The problem spaces a layout implies: its pose group; absolute EE commands whose frame is
    what the action names start with (SE(2) ``x, y, theta``: the full pose, ``x, y``: the position
    only; SE(3) ``x, y, z, qw, qx, qy, qz``, ``x, y, z, yaw`` or ``x, y, z``); the remaining action
    names pass through (a gripper). SE(3) orientations become rot6d features.

    Raises:
        ValueError: the action names start with no EE command of the pose group.
    """
    for names, frame in _COMMANDS[layout.pose]:
        if layout.actions[: len(names)] == names:
            return SpaceTemplate(
                dim=2 if layout.pose == "SE2" else 3,
                frame=frame,  # type: ignore[arg-type]
                action="absolute",
                rotation="sincos" if layout.pose == "SE2" else "rot6d",
                action_extra_names=layout.actions[len(names) :],
            )
    known = "; ".join(", ".join(names) for names, _ in _COMMANDS[layout.pose])
    raise ValueError(
        f"dataset: its action names {list(layout.actions)} start with no {layout.pose} EE command pst knows ({known})"
    )


class RecordedTask(Task):
    """A dataset's task that pst does not simulate: problem spaces from the layout, T2's λ from
    the demonstrations (`pst lambda`'s rule), sizes from the dataset; no evaluation.

    The methods that need a simulator (starts, experts, envs, OOD distance) raise
    NotImplementedError.
    """

    def __init__(self, name: str, layout: Layout, episodes: list[Episode]):
        from pst.transforms.locality import choose_lam, episode_distances

        if not episodes:
            raise ValueError(f"dataset: the {name!r} dataset holds no episodes")
        self.name = name
        self.layout = layout
        # Without entities or targets T2 has nothing to project: any λ is then T1's.
        lam = (
            choose_lam(episode_distances(episodes, layout.entities, layout.targets)).lam
            if layout.entities or layout.targets
            else 1.0
        )
        self.spec = TaskSpec(
            horizon=max(len(e) for e in episodes),
            n_demos=len(episodes),
            n_eval_id=1,
            n_eval_ood=1,
            default_lam=float(lam),
            space=space_template(layout),
            paper={},
        )

    def _no_simulator(self) -> NoReturn:
        raise NotImplementedError(f"{self.name}: a recorded dataset's task; pst has no simulator of it")

    def sample_initial_states(self, split: Split, n: int, seed: int) -> np.ndarray:
        self._no_simulator()

    def ood_distance(self, inits: np.ndarray) -> np.ndarray:
        self._no_simulator()

    def object_position(self, inits: np.ndarray) -> np.ndarray:
        self._no_simulator()

    def draw_id_region(self, ax: Axes) -> None:
        self._no_simulator()

    def collect_demos(self, n: int, seed: int) -> list[Episode]:
        self._no_simulator()

    def make_batch_env(self, inits: np.ndarray) -> BatchEnv:
        self._no_simulator()


def dataset_task(path: str | os.PathLike[str]) -> tuple[Task, Dataset]:
    """The task of the dataset `path` and the dataset: the registered task it names (which
    must have the dataset's layout), else a `RecordedTask` of it."""
    from pst.tasks import TASK_NAMES, get_task

    data = read_dataset(path)
    name, layout = data.metadata.task, data.metadata.layout
    if name not in TASK_NAMES:
        return RecordedTask(name, layout, data.episodes), data
    task = get_task(name)
    ours, theirs = layout, task.layout
    for field in ("pose", "entities", "targets", "extras", "actions"):
        if getattr(ours, field) != getattr(theirs, field):
            raise ValueError(
                f"--data: {Path(path)} names the task {name}, but its layout's {field} ({getattr(ours, field)!r}) "
                f"differ from the task's ({getattr(theirs, field)!r})"
            )
    return task, data
