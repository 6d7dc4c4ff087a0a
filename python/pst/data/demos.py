"""Scripted-expert demonstrations on disk: collected once, reused while they still match."""

from __future__ import annotations

import json
import os
from pathlib import Path

from pst.data.dataset import read_dataset, write_dataset
from pst.data.episode import Episode
from pst.tasks.base import Task


def collect_demos(task: Task, n: int, seed: int, path: str | os.PathLike[str]) -> list[Episode]:
    """`n` expert demonstrations of `task` from seed `seed`, written atomically to `path`."""
    if n < 1:
        raise ValueError(f"n: expected at least 1 demonstration, got {n}")
    episodes = task.collect_demos(n, seed)
    write_dataset(
        path, episodes, layout=task.layout, task=task.name, params=task.params(), seed=seed, source="scripted expert"
    )
    return episodes


def load_demos(task: Task, n: int, seed: int, path: str | os.PathLike[str]) -> list[Episode]:
    """The demonstrations cached at `path`, which must come from the same task, count, seed and
    task parameters (a dataset recorded before the task changed is refused, not reused)."""
    data = read_dataset(path)
    meta = data.metadata
    found = (meta.task, len(data.episodes), meta.seed)
    if found != (task.name, n, seed):
        raise ValueError(f"path: {Path(path)} holds (task, demos, seed) = {found}, not {(task.name, n, seed)}")
    if meta.params != json.loads(json.dumps(task.params())):
        raise ValueError(
            f"path: {Path(path)} was recorded with other task parameters ({meta.params}) than the task's now "
            f"({task.params()}); delete it to collect again"
        )
    return data.episodes
