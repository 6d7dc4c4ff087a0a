"""What the LeRobotDataset readers (v2.x, v3.0) and the writer share: the feature names pst
uses, checked reads of LeRobot's metadata and parquet columns, and the step rows -> `Episode`."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from pst.data.dataset import _POINT_FIELDS, _POSE_FIELDS, Layout
from pst.data.episode import Episode
from pst.transforms.observation import Observation

STATE, ENV_STATE, ACTION = "observation.state", "observation.environment_state", "action"
REWARD, SUCCESS, DONE = "next.reward", "next.success", "next.done"
# The features pst reads from a folder; `import_lerobot(columns=...)` maps each to another name.
COLUMNS = (STATE, ENV_STATE, ACTION, REWARD, SUCCESS)
PST_KEY = "pst"
_REQUIRED = object()


class LeRobotFormatError(ValueError):
    """A folder that is not a LeRobotDataset pst can read (the message names the file)."""


def state_names(layout: Layout) -> tuple[list[str], list[str]]:
    """The names of ``observation.state`` (EE pose, extras) and ``observation.environment_state``
    (entity poses, target points) that spell `layout`."""
    pose, point = _POSE_FIELDS[layout.pose], _POINT_FIELDS[layout.pose]
    state = [f"ee.{f}" for f in pose] + list(layout.extras)
    env = [f"{n}.{f}" for n in layout.entities for f in pose] + [f"{n}.{f}" for n in layout.targets for f in point]
    return state, env


def columns_of(columns: Mapping[str, str] | None) -> dict[str, str]:
    """Each feature pst reads -> the folder's name for it."""
    given = dict(columns or {})
    unknown = sorted(set(given) - set(COLUMNS))
    if unknown:
        raise ValueError(f"columns: pst reads the features {', '.join(COLUMNS)}; got {', '.join(unknown)}")
    bad = [k for k, v in given.items() if not isinstance(v, str) or not v]
    if bad:
        raise ValueError(f"columns: expected a non-empty column name for {', '.join(bad)}")
    return {c: given.get(c, c) for c in COLUMNS}


_JSON_NAMES = {list: "array", str: "string", int: "number", float: "number", bool: "boolean", type(None): "null"}


def read_json(path: Path) -> dict[str, Any]:
    """The JSON object at `path`."""
    try:
        value = json.loads(path.read_bytes())
    except FileNotFoundError:
        raise LeRobotFormatError(f"{path}: missing; not a LeRobotDataset folder") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise LeRobotFormatError(f"{path}: not JSON ({err})") from None
    if not isinstance(value, dict):
        raise LeRobotFormatError(f"{path}: a JSON {_JSON_NAMES[type(value)]} where an object belongs")
    return value


def get(record: Mapping[str, Any], key: str, kinds: type | tuple[type, ...], where: str, default: Any = _REQUIRED):
    """`record[key]`, checked to be of `kinds` (a bool never passes for a number); `default`
    when it is absent (or an error naming `where` if no default is given)."""
    if key not in record:
        if default is _REQUIRED:
            raise LeRobotFormatError(f"{where}: no {key!r}")
        return default
    value = record[key]
    kinds = kinds if isinstance(kinds, tuple) else (kinds,)
    if (isinstance(value, bool) and bool not in kinds) or not isinstance(value, kinds):
        names = " or ".join(k.__name__ for k in kinds)
        raise LeRobotFormatError(f"{where}: {key!r} is {value!r}; expected {names}")
    return value


def count(record: Mapping[str, Any], key: str, where: str, *, minimum: int = 0, default: Any = _REQUIRED) -> int:
    """A whole number `>= minimum` at `record[key]` (`default` when it is absent)."""
    if key not in record and default is not _REQUIRED:
        return default
    value = get(record, key, int, where)
    if value < minimum:
        raise LeRobotFormatError(f"{where}: {key!r} is {value}; expected at least {minimum}")
    return value


def fps_of(info: Mapping[str, Any], where: str) -> float:
    """Frames per second: a positive, finite number."""
    fps = get(info, "fps", (int, float), where)
    if not (math.isfinite(fps) and fps > 0):
        raise LeRobotFormatError(f"{where}: 'fps' is {fps!r}; expected a positive number of frames per second")
    return float(fps)


def features_of(info: Mapping[str, Any], where: str) -> dict[str, dict[str, Any]]:
    features = get(info, "features", dict, where)
    for name, feature in features.items():
        if not isinstance(feature, dict) or not isinstance(feature.get("dtype"), str):
            raise LeRobotFormatError(f"{where}: feature {name!r} is not an object with a 'dtype'")
    return features


def _names(features: dict[str, Any], name: str, where: str) -> list[str] | None:
    names = features[name].get("names") if name in features else None
    if isinstance(names, dict):  # LeRobot's motors form: {"motors": [...]}
        names = next(iter(names.values()), None) if len(names) == 1 else None
    if names is not None and (not isinstance(names, list) or not all(isinstance(n, str) for n in names)):
        raise LeRobotFormatError(f"{where}: {name}'s names are not a list of strings")
    return names


def layout_of_names(
    features: dict[str, Any], where: str, col: dict[str, str]
) -> tuple[str, tuple[str, ...], tuple[str, ...], tuple[str, ...]]:
    """The pose group, entities, targets and extras that the state features' names spell."""
    state_col, env_col = col[STATE], col[ENV_STATE]
    if state_col not in features:
        hint = f" (under another name: --column {STATE}=NAME)" if state_col == STATE else ""
        raise LeRobotFormatError(f"{where}: no {state_col!r} feature{hint}")
    state = _names(features, state_col, where)
    if state is None:
        raise LeRobotFormatError(f"{where}: {state_col} has no list of names; pst needs them (ee.x, ee.y, ...)")
    pose = next((p for p, fields in _POSE_FIELDS.items() if state[: len(fields)] == [f"ee.{f}" for f in fields]), None)
    if pose is None:
        raise LeRobotFormatError(
            f"{where}: {state_col} names must start with the EE pose, ee.x, ee.y, ee.theta (SE(2)) or "
            f"ee.x, ee.y, ee.z, ee.qw, ee.qx, ee.qy, ee.qz (SE(3)); got {state[:7]}"
        )
    extras = tuple(state[len(_POSE_FIELDS[pose]) :])
    env = _names(features, env_col, where) or []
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


def make_layout(
    pst: Mapping[str, Any],
    names: tuple[str, tuple[str, ...], tuple[str, ...], tuple[str, ...]],
    features: dict[str, Any],
    fps: float,
    col: dict[str, str],
    where: str,
) -> Layout:
    """The `Layout` of a folder: from the state names, with pst's own record (`pst`, empty for a
    folder pst did not write) supplying what names cannot (exact `dt`, init names)."""
    pose, entities, targets, extras = names
    actions = _names(features, col[ACTION], where)
    if col[ACTION] not in features:
        raise LeRobotFormatError(f"{where}: no {col[ACTION]!r} feature")
    if actions is None:
        shape = features[col[ACTION]].get("shape")
        if not (isinstance(shape, list) and len(shape) == 1 and isinstance(shape[0], int) and shape[0] > 0):
            raise LeRobotFormatError(f"{where}: {col[ACTION]} has neither names nor a shape [D]")
        actions = [f"a{i}" for i in range(shape[0])]
    try:
        return Layout(
            pose=pose,
            entities=entities,
            targets=targets,
            extras=extras,
            actions=tuple(get(pst, "actions", list, where, actions)),
            init=tuple(get(pst, "init", list, where, [])),
            dt=float(get(pst, "dt", (int, float), where, 1.0 / fps)),
        )
    except ValueError as err:
        raise LeRobotFormatError(f"{where}: {err}") from None


def read_parquet(path: Path) -> pa.Table:
    """A parquet file, its page checksums verified where the writer stored them."""
    try:
        return pq.read_table(path, page_checksum_verification=True)
    except FileNotFoundError:
        raise LeRobotFormatError(f"{path}: missing") from None
    except (OSError, pa.ArrowException) as err:
        raise LeRobotFormatError(f"{path}: not a readable parquet file ({err})") from None


def _dtype(type_: pa.DataType) -> str:
    """LeRobot's dtype name (numpy's) for a column's values, looking through list cells."""
    while pa.types.is_list(type_) or pa.types.is_fixed_size_list(type_) or pa.types.is_large_list(type_):
        type_ = type_.value_type
    if pa.types.is_string(type_) or pa.types.is_large_string(type_):
        return "string"
    try:
        return np.dtype(type_.to_pandas_dtype()).name
    except (NotImplementedError, TypeError):
        return str(type_)


def column(table: pa.Table, name: str, features: dict[str, Any], where: str, kind: str) -> np.ndarray:
    """Column `name`'s values flattened over list cells, checked against its declared dtype.

    `kind` is ``number`` (a float or integer dtype; a bool column is refused, not read as 0/1)
    or ``bool``.
    """
    if name not in table.column_names:
        raise LeRobotFormatError(f"{where}: no column {name!r}")
    stored = _dtype(table.schema.field(name).type)
    declared = features.get(name, {}).get("dtype", stored)
    if declared != stored:
        raise LeRobotFormatError(f"{where}: column {name!r} holds {stored}, but info.json declares {declared}")
    numeric = stored.startswith(("float", "int", "uint"))
    if (kind == "number" and not numeric) or (kind == "bool" and stored != "bool"):
        want = "numbers (a float or integer dtype)" if kind == "number" else "bool"
        raise LeRobotFormatError(f"{where}: column {name!r} holds {stored}; pst reads it as {want}")
    values = table.column(name).combine_chunks()
    while pa.types.is_list(values.type) or pa.types.is_fixed_size_list(values.type):
        values = values.flatten()
    if values.null_count:
        raise LeRobotFormatError(f"{where}: column {name!r} has {values.null_count} missing values")
    return values.to_numpy(zero_copy_only=False)


def vectors(table: pa.Table, name: str, width: int, features: dict[str, Any], where: str) -> np.ndarray:
    """`(T, width)` float64 of a vector feature."""
    flat = column(table, name, features, where, "number")
    if flat.size != len(table) * width:
        raise LeRobotFormatError(f"{where}: column {name!r} does not hold {width} numbers per row")
    return np.asarray(flat, dtype=np.float64).reshape(len(table), width)


def scalars(table: pa.Table, name: str, features: dict[str, Any], where: str, kind: str = "number") -> np.ndarray:
    """`(T,)` of a scalar feature (a plain column, or one-value lists as some writers store them)."""
    flat = column(table, name, features, where, kind)
    if flat.size != len(table):
        raise LeRobotFormatError(f"{where}: column {name!r} does not hold one value per row")
    return flat


def episode_of_rows(
    table: pa.Table,
    layout: Layout,
    features: dict[str, Any],
    col: dict[str, str],
    where: str,
    *,
    init: Any,
    success: Any,
    meta: Any,
) -> Episode:
    """One episode from its step rows (frame_index 0..T-1 in order) and its recorded extras
    (`init` a list of numbers or None, `success` a bool or None, `meta` an object or None;
    a None `success` is the last step's ``next.success``, False where there is none)."""
    P, Q = layout.pose_dim, layout.point_dim
    K, F, E = len(layout.entities), len(layout.targets), len(layout.extras)
    T = len(table)
    frames = scalars(table, "frame_index", features, where)
    if not np.array_equal(frames, np.arange(T)):
        raise LeRobotFormatError(f"{where}: frame_index is not 0..{T - 1} in order")
    state = vectors(table, col[STATE], P + E, features, where)
    env = vectors(table, col[ENV_STATE], K * P + F * Q, features, where) if K + F else np.zeros((T, 0))
    names = table.column_names
    rewards = scalars(table, col[REWARD], features, where) if col[REWARD] in names else np.zeros(T)
    if success is None and col[SUCCESS] in names:
        success = scalars(table, col[SUCCESS], features, where, "bool")[-1]
    if init is not None and not (
        isinstance(init, list) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in init)
    ):
        raise LeRobotFormatError(f"{where}: the episode's 'init' is {init!r}; expected a list of numbers")
    if meta is not None and not isinstance(meta, dict):
        raise LeRobotFormatError(f"{where}: the episode's 'meta' is {meta!r}; expected an object")
    return Episode(
        obs=Observation(
            ee=state[:, :P],
            entities=env[:, : K * P].reshape(T, K, P),
            targets=env[:, K * P :].reshape(T, F, Q),
            extras=state[:, P:],
        ),
        actions=vectors(table, col[ACTION], len(layout.actions), features, where),
        rewards=np.asarray(rewards, dtype=np.float64),
        init=np.asarray(init or [], dtype=np.float64),
        success=bool(success),
        meta=dict(meta or {}),
    )
