"""Reading LeRobotDataset v2.0 and v2.1 folders (one parquet file per episode), as LeRobot up to
0.3 wrote them and pst exported them before v3.0::

    DIR/meta/info.json          codebase_version, fps, features, data_path, chunks_size, totals;
                                pst's exports: a "pst" key (see `pst.data.lerobot`)
    DIR/meta/episodes.jsonl     {"episode_index", "tasks", "length"} per episode (pst's: + "init",
                                "success", "meta")
    DIR/meta/tasks.jsonl        {"task_index", "task"} per task
    DIR/data/chunk-000/episode_000000.parquet   one row per step
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pyarrow as pa

from pst.data.dataset import Layout
from pst.data.episode import Episode
from pst.data.lerobot._common import (
    PST_KEY,
    LeRobotFormatError,
    count,
    episode_of_rows,
    get,
    read_parquet,
)

DATA_PATH = "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet"


def read_jsonl(path: Path) -> list[dict[str, Any]]:
    """The objects of a JSON-lines file; a line that is not one is an error naming it."""
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise LeRobotFormatError(f"{path}: missing; not a LeRobotDataset folder") from None
    except UnicodeDecodeError as err:
        raise LeRobotFormatError(f"{path}: not text ({err})") from None
    lines = []
    for number, line in enumerate(text.splitlines(), 1):
        if line.strip():
            try:
                value = json.loads(line)
            except json.JSONDecodeError as err:
                raise LeRobotFormatError(f"{path}:{number}: not JSON ({err})") from None
            if not isinstance(value, dict):
                raise LeRobotFormatError(f"{path}:{number}: not a JSON object")
            lines.append(value)
    return lines


def pst_record(info: dict[str, Any], where: str) -> dict[str, Any]:
    return get(info, PST_KEY, dict, where, {})


def first_task(folder: Path) -> str | None:
    path = folder / "meta/tasks.jsonl"
    tasks = {}
    for number, line in enumerate(read_jsonl(path), 1):
        tasks[get(line, "task_index", int, f"{path}:{number}")] = get(line, "task", str, f"{path}:{number}")
    return tasks.get(0)


def read_episodes(
    folder: Path, info: dict[str, Any], layout: Layout, features: dict[str, Any], col: dict[str, str], where: str
) -> list[Episode]:
    """The episodes of a v2.x folder, checked against episodes.jsonl and info.json's totals."""
    path = folder / "meta/episodes.jsonl"
    lines = read_jsonl(path)
    for number, line in enumerate(lines, 1):
        count(line, "episode_index", f"{path}:{number}")
        count(line, "length", f"{path}:{number}", minimum=1)
        get(line, "success", bool, f"{path}:{number}", None)
    indices = sorted(line["episode_index"] for line in lines)
    total = count(info, "total_episodes", where, default=len(lines))
    if indices != list(range(total)):
        raise LeRobotFormatError(
            f"{path}: holds episode indices {_span(indices)}, but {where} says {total} episodes (0..{total - 1}); "
            "a line is missing or repeated"
        )
    data_path = get(info, "data_path", str, where, DATA_PATH)
    chunks_size = count(info, "chunks_size", where, minimum=1, default=1000)
    stored = len(list(folder.glob("data/*/*.parquet")))
    if stored != total:
        raise LeRobotFormatError(f"{folder / 'data'}: holds {stored} parquet files, but {path} lists {total} episodes")
    total_frames = count(info, "total_frames", where, default=None)
    episodes = []
    for line in sorted(lines, key=lambda line: line["episode_index"]):
        index = line["episode_index"]
        try:
            name = data_path.format(episode_chunk=index // chunks_size, episode_index=index)
        except (KeyError, IndexError, ValueError) as err:
            raise LeRobotFormatError(f"{where}: data_path {data_path!r} is not a path template ({err})") from None
        parquet = folder / name
        table = read_parquet(parquet)
        if len(table) != line["length"]:
            raise LeRobotFormatError(f"{parquet}: {len(table)} rows, but episodes.jsonl says {line['length']}")
        _same_episode(table, index, parquet)
        episodes.append(
            episode_of_rows(
                table,
                layout,
                features,
                col,
                str(parquet),
                init=line.get("init"),
                success=line.get("success"),
                meta=line.get("meta"),
            )
        )
    frames = sum(len(e) for e in episodes)
    if total_frames is not None and frames != total_frames:
        raise LeRobotFormatError(f"{where}: total_frames is {total_frames}, but the episodes hold {frames} steps")
    return episodes


def _same_episode(table: pa.Table, index: int, where: Path) -> None:
    if "episode_index" in table.column_names:
        stored = set(table.column("episode_index").to_pylist())
        if stored != {index}:
            raise LeRobotFormatError(f"{where}: rows of episodes {sorted(stored)} in episode {index}'s file")


def _span(indices: list[int]) -> str:
    return f"{len(indices)} ({', '.join(map(str, indices[:8]))}{', ...' if len(indices) > 8 else ''})"
