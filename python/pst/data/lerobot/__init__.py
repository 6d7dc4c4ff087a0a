"""pst datasets to and from LeRobotDataset folders (state only, no video), through pyarrow.

`export_lerobot` writes codebase version **v3.0**, the layout LeRobot 0.4 and later read
(`pst.data.lerobot.v3` has the files); `import_lerobot` reads v3.0 and the v2.0/v2.1 layout
of older LeRobot (`pst.data.lerobot.v2`). Columns of the data files (one row per step):

- ``observation.state`` `(P + E,)`: the EE pose then the extras, named ``ee.x, ee.y, ee.theta,
  gripper`` (SE(3): ``ee.x, ee.y, ee.z, ee.qw, ee.qx, ee.qy, ee.qz``);
- ``observation.environment_state`` `(K·P + F·Q,)`: each entity's pose, then each target's point,
  named ``block.x, block.y, block.theta, goal.x, goal.y`` (LeRobot's PushT uses this key for the
  object's state too); left out when the layout has no entity and no target;
- ``action`` `(D_a,)` named by the layout's action names; ``next.reward``; ``next.success`` and
  ``next.done`` (bool: the episode's success, and true, at its last step, false before);
  LeRobot's ``timestamp`` (`frame_index · dt`, float32), ``frame_index``, ``episode_index``,
  ``index``, ``task_index``.

Every float feature is stored as float64 (LeRobot reads any numpy dtype), so export then import
gives back every number bit for bit. What LeRobot's format has no place for travels in extra
keys: the state feature's ``"pst"`` entry in info.json (task parameters, seed, source, exact
`dt`, action and init names; LeRobot copies features verbatim when it rewrites a dataset, and
drops unknown top-level keys of info.json), and the episodes metadata's ``pst/init``,
``pst/success``, ``pst/meta`` columns (v2.1: info.json's ``"pst"`` key and the episode lines'
``init``, ``success``, ``meta``).

A LeRobot dataset that pst did not write imports when its state features are named in pst's
form above (the names say which numbers are the EE, which an entity or a target); its task is
its first task, its source ``lerobot``, `dt = 1 / fps`, and an episode's ``success`` the last
step's ``next.success`` (False without one). Everything is checked before it is used: info.json's
fields and totals, the episodes metadata against the data (episode indices, counts, lengths,
step indices), each column's dtype against info.json's, and the parquet page checksums where
the writer stored them; every refusal is a `LeRobotFormatError` naming the file.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

from pst import __version__
from pst.data.dataset import Dataset, DatasetMetadata, read_dataset
from pst.data.lerobot import v2, v3
from pst.data.lerobot._common import (
    COLUMNS,
    STATE,
    LeRobotFormatError,
    columns_of,
    features_of,
    fps_of,
    get,
    layout_of_names,
    make_layout,
    read_json,
)
from pst.fileio import atomic_folder

__all__ = ["COLUMNS", "CODEBASE_VERSION", "READ_VERSIONS", "LeRobotFormatError", "export_lerobot", "import_lerobot"]

CODEBASE_VERSION = v3.CODEBASE_VERSION
"""The LeRobotDataset format version written."""
READ_VERSIONS = ("v3.0", "v2.1", "v2.0")
"""The versions read."""


def export_lerobot(dataset: str | os.PathLike[str] | Dataset, out_dir: str | os.PathLike[str]) -> Path:
    """Write a pst dataset (a path or a read `Dataset`) as a LeRobotDataset v3.0 folder `out_dir`.

    `out_dir` must not exist or be empty. The folder is built beside it, synced to disk and
    renamed into place (`pst.fileio.atomic_folder`), so a failure or a crash leaves no
    half-written dataset. Returns `out_dir`.
    """
    data = dataset if isinstance(dataset, Dataset) else read_dataset(dataset)
    out_dir = Path(out_dir)
    if out_dir.exists() and (not out_dir.is_dir() or any(out_dir.iterdir())):
        raise ValueError(f"DIR: {out_dir} exists and is not an empty folder; choose a new one")
    if not data.episodes:
        raise ValueError("dataset: holds no episodes; LeRobot datasets need at least one")
    with atomic_folder(out_dir) as tmp:
        (tmp / "meta").mkdir()
        v3.write(data, tmp)
    return out_dir


def import_lerobot(folder: str | os.PathLike[str], columns: Mapping[str, str] | None = None) -> Dataset:
    """The episodes and metadata of a LeRobotDataset v3.0, v2.1 or v2.0 folder (see the module docstring).

    `columns` maps the features pst reads (`COLUMNS`: ``observation.state``, ...) to the
    folder's own names for them, e.g. ``{"observation.state": "observation.ee_pose"}``.

    Raises:
        ValueError: `columns` names a feature pst does not read.
        LeRobotFormatError: a missing or malformed file, metadata that disagrees with the data,
            another format version, or state features whose names do not say which numbers
            are the EE, entities and targets.
    """
    col = columns_of(columns)
    folder = Path(folder)
    if not folder.is_dir():
        raise LeRobotFormatError(f"DIR: {folder} is not a folder")
    info_path = folder / "meta/info.json"
    where = str(info_path)
    info = read_json(info_path)
    version = info.get("codebase_version")
    if version not in READ_VERSIONS:
        raise LeRobotFormatError(
            f"{info_path}: codebase_version {version!r}; pst reads LeRobotDataset v3.0 (what LeRobot 0.4 and later "
            "write) and v2.0/v2.1 (older LeRobot); convert older folders with LeRobot's own converters "
            "(v2.0 -> v2.1 -> v3.0)"
        )
    features = features_of(info, where)
    fps = fps_of(info, where)
    names = layout_of_names(features, where, col)
    if version == "v3.0":
        pst = v3.pst_record(features, col[STATE], where)
    else:
        pst = v2.pst_record(info, where)
    layout = make_layout(pst, names, features, fps, col, where)
    reader = v3 if version == "v3.0" else v2
    episodes = reader.read_episodes(folder, info, layout, features, col, where)
    task = get(pst, "task", str, where, None) or reader.first_task(folder) or "lerobot"
    metadata = DatasetMetadata(
        task=task,
        params=get(pst, "params", dict, where, {}),
        seed=get(pst, "seed", (int, type(None)), where, None),
        source=get(pst, "source", str, where, "lerobot"),
        layout=layout,
        pst_version=str(pst.get("pst_version", __version__)),
    )
    return Dataset(episodes=episodes, metadata=metadata)
