"""The registry of tasks, one per `--env` name; modules load lazily so that, say,
PushT works without importing MuJoCo. A new task is one module here (its `Task` subclass)
and one entry in `_TASKS`."""

from __future__ import annotations

import importlib
from typing import Literal

from pst.tasks.base import BatchEnv, Task, TeleopBinding
from pst.tasks.spec import PaperRecipe, QuickProfile, SpaceTemplate, TaskSpec

_TASKS = {
    "rust-pusht": "pst.tasks.pusht:RustPushTTask",
    "metaworld-pickplace": "pst.tasks.metaworld:PickPlaceTask",
    "metaworld-assembly": "pst.tasks.metaworld:AssemblyTask",
    "aloha-pusht": "pst.tasks.aloha_pusht:AlohaPushTTask",
}

TASK_NAMES = tuple(_TASKS)

TeleopEnv = Literal["rust-pusht", "aloha-pusht"]
"""The tasks `pst teleop` drives with the mouse: those with a `Task.teleop_binding`."""


def get_task(name: str) -> Task:
    """The task registered as `name` (one of `TASK_NAMES`)."""
    if name not in _TASKS:
        raise ValueError(f"env: unknown task {name!r}; choose one of {', '.join(TASK_NAMES)}")
    module, cls = _TASKS[name].split(":")
    return getattr(importlib.import_module(module), cls)()


__all__ = [
    "BatchEnv",
    "PaperRecipe",
    "QuickProfile",
    "SpaceTemplate",
    "Task",
    "TaskSpec",
    "TeleopBinding",
    "TeleopEnv",
    "TASK_NAMES",
    "get_task",
]
