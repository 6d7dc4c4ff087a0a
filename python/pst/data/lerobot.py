"""pst datasets to and from LeRobotDataset v2.1 folders (state only, no video), through pyarrow.

The folder is the layout `lerobot` writes for codebase version v2.1 (v2.0 is read too)::

    DIR/meta/info.json              codebase_version, fps, features, path templates, totals; "pst" key
    DIR/meta/episodes.jsonl         {"episode_index", "tasks", "length"} per episode (+ pst's "init",
                                    "success", "meta")
    DIR/meta/tasks.jsonl            {"task_index": 0, "task": <the pst task name>}
    DIR/meta/episodes_stats.jsonl   per-episode min/max/mean/std/count of every numeric feature
    DIR/meta/stats.json             the same over the whole dataset
    DIR/data/chunk-000/episode_000000.parquet   one row per step

Columns of the parquet files (one row per step):

- ``observation.state`` `(P + E,)`: the EE pose then the extras, named ``ee.x, ee.y, ee.theta,
  gripper`` (SE(3): ``ee.x, ee.y, ee.z, ee.qw, ee.qx, ee.qy, ee.qz``);
- ``observation.environment_state`` `(K·P + F·Q,)`: each entity's pose, then each target's point,
  named ``block.x, block.y, block.theta, goal.x, goal.y`` (LeRobot's PushT uses this key for the
  object's state too); left out when the layout has no entity and no target;
- ``action`` `(D_a,)` named by the layout's action names; ``next.reward``, ``next.done`` (true at
  an episode's last step); LeRobot's ``timestamp`` (`frame_index · dt`, float32), ``frame_index``,
  ``episode_index``, ``index``, ``task_index``.

Every float feature is stored as float64 (LeRobot reads any numpy dtype), so export then import
gives back every number bit for bit. What LeRobot's format has no place for travels in its
extra keys: ``info.json["pst"]`` (task parameters, seed, source, pose group, exact `dt`, the
layout's names, the init names) and the episode lines' ``init``, ``success``, ``meta``.

A LeRobot dataset that pst did not write imports when its state features are named in pst's
form above (the names say which numbers are the EE, which an entity or a target); its task is
the first of tasks.jsonl, its source ``lerobot``, `dt = 1 / fps`, and an episode's ``success`` is
its line's ``success`` or else the last step's ``next.success`` (False when neither exists).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from pst import __version__
from pst.data.dataset import _POINT_FIELDS, _POSE_FIELDS, Dataset, DatasetMetadata, Layout, read_dataset
from pst.data.episode import Episode
from pst.fileio import atomic_folder
from pst.transforms.observation import Observation

CODEBASE_VERSION = "v2.1"
"""The LeRobotDataset format version written; v2.0 and v2.1 are read."""
READ_VERSIONS = ("v2.0", "v2.1")
CHUNKS_SIZE = 1000
"""Episodes per data chunk folder (LeRobot's default)."""
DATA_PATH = "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet"
STATE, ENV_STATE, ACTION = "observation.state", "observation.environment_state", "action"
REWARD, SUCCESS = "next.reward", "next.success"
# The features pst reads from a folder; `import_lerobot(columns=...)` maps each to another name.
COLUMNS = (STATE, ENV_STATE, ACTION, REWARD, SUCCESS)
PST_KEY = "pst"


class LeRobotFormatError(ValueError):
    """A folder that is not a LeRobotDataset pst can read (the message names the file)."""


def _scalar(dtype: str) -> dict[str, Any]:
    return {"dtype": dtype, "shape": [1], "names": None}


def _state_names(layout: Layout) -> tuple[list[str], list[str]]:
    pose, point = _POSE_FIELDS[layout.pose], _POINT_FIELDS[layout.pose]
    state = [f"ee.{f}" for f in pose] + list(layout.extras)
    env = [f"{n}.{f}" for n in layout.entities for f in pose] + [f"{n}.{f}" for n in layout.targets for f in point]
    return state, env


def _stats(values: np.ndarray) -> dict[str, Any]:
    """LeRobot's per-feature statistics of `(T, D)` values: one number per column."""
    values = values.astype(np.float64).reshape(len(values), -1)
    return {
        "min": values.min(axis=0).tolist(),
        "max": values.max(axis=0).tolist(),
        "mean": values.mean(axis=0).tolist(),
        "std": values.std(axis=0).tolist(),
        "count": [len(values)],
    }


def _merge_stats(per_episode: list[dict[str, Any]]) -> dict[str, Any]:
    """Whole-dataset statistics from per-episode ones (count-weighted mean and variance)."""
    out = {}
    for key in per_episode[0]:
        counts = np.array([s[key]["count"][0] for s in per_episode], dtype=np.float64)
        means = np.array([s[key]["mean"] for s in per_episode])
        stds = np.array([s[key]["std"] for s in per_episode])
        mean = (counts[:, None] * means).sum(0) / counts.sum()
        var = (counts[:, None] * (stds**2 + (means - mean) ** 2)).sum(0) / counts.sum()
        out[key] = {
            "min": np.min([s[key]["min"] for s in per_episode], axis=0).tolist(),
            "max": np.max([s[key]["max"] for s in per_episode], axis=0).tolist(),
            "mean": mean.tolist(),
            "std": np.sqrt(var).tolist(),
            "count": [int(counts.sum())],
        }
    return out


def _fixed(values: np.ndarray) -> pa.Array:
    """`(T, D)` float64 as a fixed-size list column (HF datasets' `Sequence(length=D)`)."""
    values = np.ascontiguousarray(values, dtype=np.float64)
    return pa.FixedSizeListArray.from_arrays(pa.array(values.reshape(-1)), values.shape[1])


def _write_json(path: Path, value: Any) -> None:
    path.write_text(json.dumps(value, indent=4, allow_nan=False) + "\n")


def _write_jsonl(path: Path, lines: Sequence[dict[str, Any]]) -> None:
    path.write_text("".join(json.dumps(line, allow_nan=False) + "\n" for line in lines))


def export_lerobot(dataset: str | os.PathLike[str] | Dataset, out_dir: str | os.PathLike[str]) -> Path:
    """Write a pst dataset (a path or a read `Dataset`) as a LeRobotDataset v2.1 folder `out_dir`.

    `out_dir` must not exist or be empty. The folder is built beside it and renamed into place,
    so a failure leaves no half-written dataset. Returns `out_dir`.
    """
    data = dataset if isinstance(dataset, Dataset) else read_dataset(dataset)
    out_dir = Path(out_dir)
    if out_dir.exists() and (not out_dir.is_dir() or any(out_dir.iterdir())):
        raise ValueError(f"DIR: {out_dir} exists and is not an empty folder; choose a new one")
    if not data.episodes:
        raise ValueError("dataset: holds no episodes; LeRobot datasets need at least one")
    m, layout = data.metadata, data.metadata.layout
    state_names, env_names = _state_names(layout)
    features: dict[str, Any] = {STATE: {"dtype": "float64", "shape": [len(state_names)], "names": state_names}}
    if env_names:
        features[ENV_STATE] = {"dtype": "float64", "shape": [len(env_names)], "names": env_names}
    features[ACTION] = {"dtype": "float64", "shape": [len(layout.actions)], "names": list(layout.actions)}
    features[REWARD] = _scalar("float64")
    features["next.done"] = _scalar("bool")
    for name, dtype in (
        ("timestamp", "float32"),
        ("frame_index", "int64"),
        ("episode_index", "int64"),
        ("index", "int64"),
        ("task_index", "int64"),
    ):
        features[name] = _scalar(dtype)
    fps = 1.0 / layout.dt
    n_frames = sum(len(e) for e in data.episodes)
    info = {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": None,
        "total_episodes": len(data.episodes),
        "total_frames": n_frames,
        "total_tasks": 1,
        "total_videos": 0,
        "total_chunks": (len(data.episodes) - 1) // CHUNKS_SIZE + 1,
        "chunks_size": CHUNKS_SIZE,
        "fps": round(fps) if abs(fps - round(fps)) < 1e-9 else fps,
        "splits": {"train": f"0:{len(data.episodes)}"},
        "data_path": DATA_PATH,
        "video_path": None,
        "features": features,
        PST_KEY: {
            "task": m.task,
            "params": m.params,
            "seed": m.seed,
            "source": m.source,
            "pose": layout.pose,
            "dt": layout.dt,
            "entities": list(layout.entities),
            "targets": list(layout.targets),
            "extras": list(layout.extras),
            "actions": list(layout.actions),
            "init": list(layout.init),
            "pst_version": m.pst_version,
        },
    }
    with atomic_folder(out_dir) as tmp:
        (tmp / "meta").mkdir()
        episode_lines, stats_lines, index = [], [], 0
        for i, episode in enumerate(data.episodes):
            T = len(episode)
            o = episode.obs
            columns = {STATE: np.concatenate([o.ee, o.extras], axis=1)}
            if env_names:
                columns[ENV_STATE] = np.concatenate([o.entities.reshape(T, -1), o.targets.reshape(T, -1)], axis=1)
            columns[ACTION] = episode.actions
            scalars = {
                REWARD: np.asarray(episode.rewards, dtype=np.float64),
                "next.done": np.arange(T) == T - 1,
                "timestamp": (np.arange(T) * layout.dt).astype(np.float32),
                "frame_index": np.arange(T, dtype=np.int64),
                "episode_index": np.full(T, i, dtype=np.int64),
                "index": np.arange(index, index + T, dtype=np.int64),
                "task_index": np.zeros(T, dtype=np.int64),
            }
            table = pa.table(
                {**{k: _fixed(v) for k, v in columns.items()}, **{k: pa.array(v) for k, v in scalars.items()}}
            )
            path = tmp / DATA_PATH.format(episode_chunk=i // CHUNKS_SIZE, episode_index=i)
            path.parent.mkdir(parents=True, exist_ok=True)
            pq.write_table(table, path)
            episode_lines.append(
                {
                    "episode_index": i,
                    "tasks": [m.task],
                    "length": T,
                    "init": np.asarray(episode.init, dtype=np.float64).tolist(),
                    "success": bool(episode.success),
                    "meta": dict(episode.meta),
                }
            )
            stats = {k: _stats(v) for k, v in {**columns, **scalars}.items()}
            stats_lines.append({"episode_index": i, "stats": stats})
            index += T
        _write_json(tmp / "meta/info.json", info)
        _write_jsonl(tmp / "meta/episodes.jsonl", episode_lines)
        _write_jsonl(tmp / "meta/tasks.jsonl", [{"task_index": 0, "task": m.task}])
        _write_jsonl(tmp / "meta/episodes_stats.jsonl", stats_lines)
        _write_json(tmp / "meta/stats.json", _merge_stats([s["stats"] for s in stats_lines]))
    return out_dir


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise LeRobotFormatError(f"{path}: missing; not a LeRobotDataset folder") from None
    except json.JSONDecodeError as err:
        raise LeRobotFormatError(f"{path}: not JSON ({err})") from None


def _read_jsonl(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        raise LeRobotFormatError(f"{path}: missing; not a LeRobotDataset folder")
    lines = []
    for number, line in enumerate(path.read_text().splitlines(), 1):
        if line.strip():
            try:
                lines.append(json.loads(line))
            except json.JSONDecodeError as err:
                raise LeRobotFormatError(f"{path}:{number}: not JSON ({err})") from None
    return lines


def _layout_of_names(
    info: dict[str, Any], where: Path, col: dict[str, str]
) -> tuple[str, tuple[str, ...], tuple[str, ...], tuple[str, ...]]:
    """The pose group, entities, targets and extras that the state features' names spell."""
    features = info["features"]
    state_col, env_col = col[STATE], col[ENV_STATE]
    if state_col not in features:
        hint = f" (under another name: --column {STATE}=NAME)" if state_col == STATE else ""
        raise LeRobotFormatError(f"{where}: no {state_col!r} feature{hint}")
    state = features[state_col].get("names")
    if not isinstance(state, list) or not all(isinstance(n, str) for n in state):
        raise LeRobotFormatError(f"{where}: {state_col} has no list of names; pst needs them (ee.x, ee.y, ...)")
    pose = next((p for p, fields in _POSE_FIELDS.items() if state[: len(fields)] == [f"ee.{f}" for f in fields]), None)
    if pose is None:
        raise LeRobotFormatError(
            f"{where}: {state_col} names must start with the EE pose, ee.x, ee.y, ee.theta (SE(2)) or "
            f"ee.x, ee.y, ee.z, ee.qw, ee.qx, ee.qy, ee.qz (SE(3)); got {state[:7]}"
        )
    extras = tuple(state[len(_POSE_FIELDS[pose]) :])
    env = features.get(env_col, {}).get("names") or []
    pose_fields, point_fields = _POSE_FIELDS[pose], _POINT_FIELDS[pose]
    entities: list[str] = []
    targets: list[str] = []
    i = 0
    while i < len(env):
        name = env[i].rsplit(".", 1)[0]
        if env[i : i + len(pose_fields)] == [f"{name}.{f}" for f in pose_fields] and not targets:
            entities.append(name)
            i += len(pose_fields)
        elif env[i : i + len(point_fields)] == [f"{name}.{f}" for f in point_fields]:
            targets.append(name)
            i += len(point_fields)
        else:
            raise LeRobotFormatError(
                f"{where}: {env_col} names must be entity poses (NAME.{', NAME.'.join(pose_fields)}) then target "
                f"points (NAME.{', NAME.'.join(point_fields)}); stuck at {env[i:i + len(pose_fields)]}"
            )
    return pose, tuple(entities), tuple(targets), extras


def _flat(table: pa.Table, name: str, where: str) -> tuple[np.ndarray, int]:
    """Column `name`'s numbers, flattened over list cells, and its row count."""
    if name not in table.column_names:
        raise LeRobotFormatError(f"{where}: no column {name!r}")
    column = table.column(name).combine_chunks()
    if pa.types.is_list(column.type) or pa.types.is_fixed_size_list(column.type):
        column = column.flatten()
    return column.to_numpy(zero_copy_only=False), len(table)


def _vectors(table: pa.Table, name: str, width: int, where: str) -> np.ndarray:
    """`(T, width)` float64 of a vector feature."""
    flat, rows = _flat(table, name, where)
    if flat.size != rows * width:
        raise LeRobotFormatError(f"{where}: column {name!r} does not hold {width} numbers per row")
    return np.asarray(flat, dtype=np.float64).reshape(rows, width)


def _scalars(table: pa.Table, name: str, where: str) -> np.ndarray:
    """`(T,)` of a scalar feature (a plain column, or one-number lists as some writers store them)."""
    flat, rows = _flat(table, name, where)
    if flat.size != rows:
        raise LeRobotFormatError(f"{where}: column {name!r} does not hold one value per row")
    return flat


def _columns(columns: Mapping[str, str] | None) -> dict[str, str]:
    """Each feature pst reads -> the folder's name for it."""
    given = dict(columns or {})
    unknown = sorted(set(given) - set(COLUMNS))
    if unknown:
        raise ValueError(f"columns: pst reads the features {', '.join(COLUMNS)}; got {', '.join(unknown)}")
    bad = [k for k, v in given.items() if not isinstance(v, str) or not v]
    if bad:
        raise ValueError(f"columns: expected a non-empty column name for {', '.join(bad)}")
    return {c: given.get(c, c) for c in COLUMNS}


def import_lerobot(folder: str | os.PathLike[str], columns: Mapping[str, str] | None = None) -> Dataset:
    """The episodes and metadata of a LeRobotDataset v2.0/v2.1 folder (see the module docstring).

    `columns` maps the features pst reads (`COLUMNS`: ``observation.state``, ...) to the
    folder's own names for them, e.g. ``{"observation.state": "observation.ee_pose"}``.

    Raises:
        ValueError: `columns` names a feature pst does not read.
        LeRobotFormatError: a missing or malformed file, another format version, or state
            features whose names do not say which numbers are the EE, entities and targets.
    """
    col = _columns(columns)
    folder = Path(folder)
    if not folder.is_dir():
        raise LeRobotFormatError(f"DIR: {folder} is not a folder")
    info_path = folder / "meta/info.json"
    info = _read_json(info_path)
    version = info.get("codebase_version")
    if version not in READ_VERSIONS:
        raise LeRobotFormatError(
            f"{info_path}: codebase_version {version!r}; pst reads LeRobotDataset {' and '.join(READ_VERSIONS)} "
            "(convert v3.0 folders back with lerobot's own tools)"
        )
    pose, entities, targets, extras = _layout_of_names(info, info_path, col)
    pst = info.get(PST_KEY, {})
    action_names = info["features"].get(col[ACTION], {}).get("names")
    if not isinstance(action_names, list):
        width = info["features"].get(col[ACTION], {}).get("shape", [0])[0]
        action_names = [f"a{i}" for i in range(width)]
    fps = float(info["fps"])
    tasks = {t["task_index"]: t["task"] for t in _read_jsonl(folder / "meta/tasks.jsonl")}
    layout = Layout(
        pose=pose,
        entities=entities,
        targets=targets,
        extras=extras,
        actions=tuple(pst.get("actions", action_names)),
        init=tuple(pst.get("init", ())),
        dt=float(pst.get("dt", 1.0 / fps)),
    )
    lines = sorted(_read_jsonl(folder / "meta/episodes.jsonl"), key=lambda line: line["episode_index"])
    data_path = info.get("data_path", DATA_PATH)
    chunks_size = int(info.get("chunks_size", CHUNKS_SIZE))
    P, Q = layout.pose_dim, layout.point_dim
    K, F, E = len(entities), len(targets), len(extras)
    episodes = []
    for line in lines:
        index = int(line["episode_index"])
        path = folder / data_path.format(episode_chunk=index // chunks_size, episode_index=index)
        where = str(path)
        try:
            table = pq.read_table(path)
        except (OSError, pa.ArrowException) as err:
            raise LeRobotFormatError(f"{path}: not a readable parquet file ({err})") from None
        state = _vectors(table, col[STATE], P + E, where)
        T = len(state)
        if T != int(line["length"]):
            raise LeRobotFormatError(f"{where}: {T} rows, but episodes.jsonl says {line['length']}")
        frames = _scalars(table, "frame_index", where)
        if not np.array_equal(frames, np.arange(T)):
            raise LeRobotFormatError(f"{where}: frame_index is not 0..{T - 1} in order")
        env = _vectors(table, col[ENV_STATE], K * P + F * Q, where) if K + F else np.zeros((T, 0))
        names = table.column_names
        rewards = (
            np.asarray(_scalars(table, col[REWARD], where), dtype=np.float64) if col[REWARD] in names else np.zeros(T)
        )
        if "success" in line:
            success = bool(line["success"])
        else:
            success = bool(_scalars(table, col[SUCCESS], where)[-1]) if col[SUCCESS] in names else False
        episodes.append(
            Episode(
                obs=Observation(
                    ee=state[:, :P],
                    entities=env[:, : K * P].reshape(T, K, P),
                    targets=env[:, K * P :].reshape(T, F, Q),
                    extras=state[:, P:],
                ),
                actions=_vectors(table, col[ACTION], len(layout.actions), where),
                rewards=rewards,
                init=np.asarray(line.get("init", []), dtype=np.float64),
                success=success,
                meta=dict(line.get("meta", {})),
            )
        )
    metadata = DatasetMetadata(
        task=pst.get("task", tasks.get(0, "lerobot")),
        params=pst.get("params", {}),
        seed=pst.get("seed"),
        source=pst.get("source", "lerobot"),
        layout=layout,
        pst_version=str(pst.get("pst_version", __version__)),
    )
    return Dataset(episodes=episodes, metadata=metadata)
