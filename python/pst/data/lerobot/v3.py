"""LeRobotDataset v3.0 (what LeRobot 0.4 and later read and write): the folder's files, written
from pst episodes and read back into them. The layout (`pst.data.lerobot` has the columns)::

    DIR/meta/info.json       codebase_version "v3.0", fps, features, path templates, totals
    DIR/meta/tasks.parquet   task_index, task (pandas' index)
    DIR/meta/episodes/chunk-000/file-000.parquet   one row per episode: episode_index, tasks,
                             length, data/chunk_index, data/file_index, dataset_from_index,
                             dataset_to_index, stats/FEATURE/STAT, meta/episodes/*; pst's pst/init,
                             pst/success, pst/meta
    DIR/meta/stats.json      min, max, mean, std, count, q01..q99 of every feature
    DIR/data/chunk-000/file-000.parquet   the steps of many episodes, one row group per episode
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from pst.data.dataset import Dataset, Layout
from pst.data.episode import Episode
from pst.data.lerobot._common import (
    ACTION,
    DONE,
    ENV_STATE,
    PST_KEY,
    REWARD,
    STATE,
    SUCCESS,
    LeRobotFormatError,
    count,
    episode_of_rows,
    get,
    read_parquet,
    scalars,
    state_names,
)

CODEBASE_VERSION = "v3.0"
CHUNKS_SIZE = 1000
"""Files per chunk folder (LeRobot's default)."""
DATA_FILE_BYTES = 100 * 2**20
"""A data file holds episodes until their numbers reach this size (LeRobot's 100 MB default)."""
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
_BOOKKEEPING = (
    ("timestamp", "float32"),
    ("frame_index", "int64"),
    ("episode_index", "int64"),
    ("index", "int64"),
    ("task_index", "int64"),
)
# pandas' record of tasks.parquet, so that LeRobot's `pd.read_parquet` makes the task its index.
_TASKS_PANDAS = {
    "index_columns": ["task"],
    "column_indexes": [],
    "columns": [
        {
            "name": "task_index",
            "field_name": "task_index",
            "pandas_type": "int64",
            "numpy_type": "int64",
            "metadata": None,
        },
        {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": None},
    ],
    "attributes": {},
    "creator": {"library": "pyarrow", "version": pa.__version__},
    "pandas_version": "2.2.0",
}


def _stats(values: np.ndarray) -> dict[str, np.ndarray]:
    """LeRobot's statistics of `(T, D)` values: each `(D,)`, ``count`` `(1,)`."""
    values = values.astype(np.float64).reshape(len(values), -1)
    out = {
        "min": values.min(axis=0),
        "max": values.max(axis=0),
        "mean": values.mean(axis=0),
        "std": values.std(axis=0),
        "count": np.array([len(values)]),
    }
    for q in QUANTILES:
        out[f"q{round(q * 100):02d}"] = np.quantile(values, q, axis=0)
    return out


def _merge_stats(per_episode: list[dict[str, dict[str, np.ndarray]]]) -> dict[str, dict[str, list]]:
    """Whole-dataset statistics from per-episode ones: count-weighted mean and variance, and
    (as LeRobot aggregates them) count-weighted quantiles."""
    out = {}
    for key in per_episode[0]:
        stats = [s[key] for s in per_episode]
        w = np.array([s["count"][0] for s in stats], dtype=np.float64)[:, None] / sum(s["count"][0] for s in stats)
        mean = (w * np.array([s["mean"] for s in stats])).sum(0)
        var = (w * (np.array([s["std"] for s in stats]) ** 2 + (np.array([s["mean"] for s in stats]) - mean) ** 2)).sum(
            0
        )
        merged = {
            "min": np.min([s["min"] for s in stats], axis=0),
            "max": np.max([s["max"] for s in stats], axis=0),
            "mean": mean,
            "std": np.sqrt(var),
            "count": np.array([sum(int(s["count"][0]) for s in stats)]),
        }
        for q in stats[0]:
            if q.startswith("q"):
                merged[q] = (w * np.array([s[q] for s in stats])).sum(0)
        out[key] = {k: v.tolist() for k, v in merged.items()}
    return out


def _fixed(values: np.ndarray) -> pa.Array:
    """`(T, D)` float64 as a fixed-size list column (HF datasets' `Sequence(length=D)`)."""
    values = np.ascontiguousarray(values, dtype=np.float64)
    return pa.FixedSizeListArray.from_arrays(pa.array(values.reshape(-1)), values.shape[1])


def features_of_layout(data: Dataset) -> dict[str, Any]:
    """info.json's features for `data`; the state feature carries pst's own record, because
    LeRobot copies features verbatim wherever it rewrites a dataset but drops unknown
    top-level keys of info.json."""
    m, layout = data.metadata, data.metadata.layout
    state, env = state_names(layout)
    pst = {
        "task": m.task,
        "params": m.params,
        "seed": m.seed,
        "source": m.source,
        "dt": layout.dt,
        "actions": list(layout.actions),
        "init": list(layout.init),
        "pst_version": m.pst_version,
    }
    features: dict[str, Any] = {STATE: {"dtype": "float64", "shape": [len(state)], "names": state, PST_KEY: pst}}
    if env:
        features[ENV_STATE] = {"dtype": "float64", "shape": [len(env)], "names": env}
    features[ACTION] = {"dtype": "float64", "shape": [len(layout.actions)], "names": list(layout.actions)}
    for name, dtype in ((REWARD, "float64"), (SUCCESS, "bool"), (DONE, "bool"), *_BOOKKEEPING):
        features[name] = {"dtype": dtype, "shape": [1], "names": None}
    return features


def _frames(episode: Episode, i: int, first: int, dt: float, with_env: bool) -> dict[str, np.ndarray]:
    """The step columns of episode `i`, whose first step has global index `first`."""
    T, o = len(episode), episode.obs
    columns = {STATE: np.concatenate([o.ee, o.extras], axis=1)}
    if with_env:
        columns[ENV_STATE] = np.concatenate([o.entities.reshape(T, -1), o.targets.reshape(T, -1)], axis=1)
    last = np.arange(T) == T - 1
    return {
        **columns,
        ACTION: np.asarray(episode.actions, dtype=np.float64),
        REWARD: np.asarray(episode.rewards, dtype=np.float64),
        SUCCESS: last & bool(episode.success),
        DONE: last,
        "timestamp": (np.arange(T) * dt).astype(np.float32),
        "frame_index": np.arange(T, dtype=np.int64),
        "episode_index": np.full(T, i, dtype=np.int64),
        "index": np.arange(first, first + T, dtype=np.int64),
        "task_index": np.zeros(T, dtype=np.int64),
    }


def _next_file(chunk: int, file: int) -> tuple[int, int]:
    return (chunk + 1, 0) if file + 1 == CHUNKS_SIZE else (chunk, file + 1)


def write(data: Dataset, root: Path) -> dict[str, Any]:
    """Write `data` (at least one episode) as a v3.0 folder's files under `root`; returns info.json's content.

    Every parquet file stores page checksums (`import_lerobot` verifies them).
    """
    m, layout = data.metadata, data.metadata.layout
    features = features_of_layout(data)
    vector = {STATE, ENV_STATE, ACTION}
    fps = 1.0 / layout.dt
    episode_rows: list[dict[str, Any]] = []
    all_stats = []
    chunk, file, size, first, writer = 0, 0, 0, 0, None
    try:
        for i, episode in enumerate(data.episodes):
            frames = _frames(episode, i, first, layout.dt, ENV_STATE in features)
            nbytes = sum(v.nbytes for v in frames.values())
            if writer is not None and size + nbytes > DATA_FILE_BYTES:
                writer.close()
                writer, size = None, 0
                chunk, file = _next_file(chunk, file)
            table = pa.table({k: _fixed(v) if k in vector else pa.array(v) for k, v in frames.items()})
            if writer is None:
                path = root / DATA_PATH.format(chunk_index=chunk, file_index=file)
                path.parent.mkdir(parents=True, exist_ok=True)
                writer = pq.ParquetWriter(path, table.schema, compression="snappy", write_page_checksum=True)
            writer.write_table(table)  # one row group per episode, as LeRobot writes them
            size += nbytes
            stats = {k: _stats(v) for k, v in frames.items()}
            all_stats.append(stats)
            episode_rows.append(
                {
                    "episode_index": i,
                    "tasks": [m.task],
                    "length": len(episode),
                    "data/chunk_index": chunk,
                    "data/file_index": file,
                    "dataset_from_index": first,
                    "dataset_to_index": first + len(episode),
                    **{f"stats/{k}/{s}": v.tolist() for k, st in stats.items() for s, v in st.items()},
                    "meta/episodes/chunk_index": 0,
                    "meta/episodes/file_index": 0,
                    "pst/init": np.asarray(episode.init, dtype=np.float64).tolist(),
                    "pst/success": bool(episode.success),
                    "pst/meta": json.dumps(dict(episode.meta), allow_nan=False),
                }
            )
            first += len(episode)
    finally:
        if writer is not None:
            writer.close()
    episodes = pa.Table.from_pylist(episode_rows)
    path = root / EPISODES_PATH.format(chunk_index=0, file_index=0)
    path.parent.mkdir(parents=True)
    pq.write_table(episodes, path, write_page_checksum=True)
    tasks = pa.table({"task_index": pa.array([0], pa.int64()), "task": [m.task]})
    tasks = tasks.replace_schema_metadata({"pandas": json.dumps(_TASKS_PANDAS)})
    pq.write_table(tasks, root / "meta/tasks.parquet", write_page_checksum=True)
    (root / "meta/stats.json").write_text(json.dumps(_merge_stats(all_stats), indent=4, allow_nan=False) + "\n")
    info = {
        "codebase_version": CODEBASE_VERSION,
        "fps": round(fps) if abs(fps - round(fps)) < 1e-9 else fps,
        "features": features,
        "total_episodes": len(data.episodes),
        "total_frames": first,
        "total_tasks": 1,
        "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": DATA_FILE_BYTES // 2**20,
        "video_files_size_in_mb": 200,
        "data_path": DATA_PATH,
        "video_path": None,
        "robot_type": None,
        "splits": {"train": f"0:{len(data.episodes)}"},
    }
    (root / "meta/info.json").write_text(json.dumps(info, indent=4, allow_nan=False) + "\n")
    return info


def pst_record(features: dict[str, Any], state_col: str, where: str) -> dict[str, Any]:
    return get(features.get(state_col, {}), PST_KEY, dict, f"{where}: feature {state_col}", {})


def first_task(folder: Path) -> str | None:
    path = folder / "meta/tasks.parquet"
    table = read_parquet(path)
    if not {"task_index", "task"} <= set(table.column_names):
        raise LeRobotFormatError(f"{path}: no 'task_index' and 'task' columns")
    tasks = dict(zip(table.column("task_index").to_pylist(), table.column("task").to_pylist()))
    return tasks.get(0)


def _episode_rows(folder: Path) -> list[tuple[str, dict[str, Any]]]:
    """Every row of meta/episodes/*/*.parquet (stats left out), each with where it is."""
    files = sorted((folder / "meta/episodes").glob("*/*.parquet"))
    if not files:
        raise LeRobotFormatError(f"{folder / 'meta/episodes'}: no parquet files; not a LeRobotDataset v3.0 folder")
    rows = []
    for path in files:
        table = read_parquet(path)
        table = table.select([n for n in table.column_names if not n.startswith("stats/")])
        rows += [(f"{path} row {i}", row) for i, row in enumerate(table.to_pylist())]
    return rows


def read_episodes(
    folder: Path, info: dict[str, Any], layout: Layout, features: dict[str, Any], col: dict[str, str], where: str
) -> list[Episode]:
    """The episodes of a v3.0 folder, checked against its episodes metadata and info.json's totals."""
    rows = _episode_rows(folder)
    for at, row in rows:
        count(row, "episode_index", at)
        length = count(row, "length", at, minimum=1)
        for key in ("data/chunk_index", "data/file_index"):
            count(row, key, at)
        start, stop = count(row, "dataset_from_index", at), count(row, "dataset_to_index", at)
        if stop - start != length:
            raise LeRobotFormatError(
                f"{at}: dataset_from_index..dataset_to_index is {start}..{stop}, but length {length}"
            )
        get(row, "pst/success", (bool, type(None)), at, None)
        get(row, "pst/init", (list, type(None)), at, None)
        get(row, "pst/meta", (str, type(None)), at, None)
    indices = sorted(row["episode_index"] for _, row in rows)
    total = count(info, "total_episodes", where)
    if indices != list(range(total)):
        raise LeRobotFormatError(
            f"{folder / 'meta/episodes'}: holds episode indices {indices[:8]}{' ...' if len(indices) > 8 else ''} "
            f"({len(indices)}), but {where} says {total} episodes (0..{total - 1}); a row is missing or repeated"
        )
    total_frames = count(info, "total_frames", where)
    if sum(row["length"] for _, row in rows) != total_frames:
        raise LeRobotFormatError(
            f"{where}: total_frames is {total_frames}, but the lengths in {folder / 'meta/episodes'} sum to "
            f"{sum(row['length'] for _, row in rows)}"
        )
    data_path = get(info, "data_path", str, where)
    by_file: dict[tuple[int, int], list[tuple[str, dict[str, Any]]]] = {}
    for at, row in sorted(rows, key=lambda r: r[1]["episode_index"]):
        by_file.setdefault((row["data/chunk_index"], row["data/file_index"]), []).append((at, row))
    stored = {p.resolve() for p in folder.glob("data/*/*.parquet")}
    episodes: dict[int, Episode] = {}
    for (chunk, file), members in by_file.items():
        try:
            path = folder / data_path.format(chunk_index=chunk, file_index=file)
        except (KeyError, IndexError, ValueError) as err:
            raise LeRobotFormatError(f"{where}: data_path {data_path!r} is not a path template ({err})") from None
        stored.discard(path.resolve())
        table = read_parquet(path)
        owner = scalars(table, "episode_index", features, str(path))
        if len(table) != sum(row["length"] for _, row in members):
            raise LeRobotFormatError(
                f"{path}: {len(table)} rows, but the episodes metadata puts "
                f"{sum(row['length'] for _, row in members)} steps of {len(members)} episodes in it"
            )
        # Each episode's rows through one stable sort, not a scan of the whole file per episode.
        order = np.argsort(owner, kind="stable")
        grouped = owner[order]
        for at, row in members:
            index = row["episode_index"]
            lo, hi = np.searchsorted(grouped, index, "left"), np.searchsorted(grouped, index, "right")
            rows_of = table.take(order[lo:hi])
            if len(rows_of) != row["length"]:
                raise LeRobotFormatError(
                    f"{path}: episode {index} has {len(rows_of)} rows, but {at} says {row['length']}"
                )
            if "index" in rows_of.column_names:
                got = scalars(rows_of, "index", features, str(path))
                if not np.array_equal(got, np.arange(row["dataset_from_index"], row["dataset_to_index"])):
                    raise LeRobotFormatError(
                        f"{path}: episode {index}'s 'index' column is not {at}'s "
                        f"dataset_from_index..dataset_to_index ({row['dataset_from_index']}..{row['dataset_to_index']})"
                    )
            meta = row.get("pst/meta")
            try:
                meta = None if meta is None else json.loads(meta)
            except json.JSONDecodeError as err:
                raise LeRobotFormatError(f"{at}: pst/meta is not JSON ({err})") from None
            episodes[index] = episode_of_rows(
                rows_of,
                layout,
                features,
                col,
                f"{path} (episode {index})",
                init=row.get("pst/init"),
                success=row.get("pst/success"),
                meta=meta,
            )
    if stored:
        raise LeRobotFormatError(f"{sorted(stored)[0]}: a data file no episode of meta/episodes refers to")
    return [episodes[i] for i in range(total)]
