"""Demonstration datasets as MCAP files: structured world-frame episodes, self-describing.

File layout (MCAP, zstd-compressed chunks with CRCs, profile ``pst``):

- channel ``/pst/step`` (schema ``pst.Step``, JSON with a ``jsonschema`` schema), one message per
  env step, log time = the step's start on one clock laid end to end over the episodes
  (``layout.dt`` seconds per step)::

      {"episode": 0, "step": 17,
       "ee": [x, y, theta],                       # or [x, y, z, qw, qx, qy, qz]
       "entities": {"block": [x, y, theta]},      # one pose per named entity
       "targets": {"goal": [x, y]},               # or [x, y, z]
       "extras": {"gripper": 0.3},                # named scalars, may be {}
       "action": [x, y],                          # ordered as layout.actions
       "reward": -123.4}

- channel ``/pst/episode`` (schema ``pst.Episode``), one message per episode, logged after its
  last step: ``{"episode", "length", "init", "success", "meta"}``.
- metadata record ``pst.dataset`` (strings; JSON where marked): ``format_version``, ``task``,
  ``params`` (JSON), ``seed`` (JSON: int or null), ``source``, ``pst_version``, ``n_episodes``,
  ``pose`` (``SE2``/``SE3``), ``pose_convention``, ``dt``, and the names in ``layout`` (JSON lists).

The schemas are generated for each dataset from its `Layout`, so every array's length and the
meaning of each of its numbers (``prefixItems`` titles) travel inside the file; Foxglove and the
``mcap`` package read it without pst. Floats are written as the shortest decimal that parses
back to the same float64, so a round trip is bit-exact.

The bytes are written and read by the Rust crate ``pst-dataset`` (through ``pst._native``);
this module checks the episodes, converts them to and from its arrays, and writes atomically.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from pst import __version__, _native
from pst._native import DatasetError
from pst.data.episode import Episode
from pst.fileio import write_atomic
from pst.transforms.observation import Observation

__all__ = ["Dataset", "DatasetError", "DatasetMetadata", "Layout", "read_dataset", "write_dataset"]

FORMAT_VERSION = _native.DATASET_FORMAT_VERSION

Pose = Literal["SE2", "SE3"]

_POSE_FIELDS: dict[Pose, tuple[str, ...]] = {
    "SE2": ("x", "y", "theta"),
    "SE3": ("x", "y", "z", "qw", "qx", "qy", "qz"),
}
_POINT_FIELDS: dict[str, tuple[str, ...]] = {"SE2": ("x", "y"), "SE3": ("x", "y", "z")}


@dataclass(frozen=True)
class Layout:
    """What each number of a task's episodes means; recorded in (and read back from) datasets.

    Attributes:
        pose: the pose group: ``SE2`` (poses `(3,)`, targets `(2,)`) or ``SE3`` (poses `(7,)`,
            targets `(3,)`).
        entities: names of `Observation.entities` along `K`, e.g. ``("block",)``.
        targets: names of `Observation.targets` along `F`, e.g. ``("goal",)``.
        extras: names of `Observation.extras` along `E`, e.g. ``("gripper",)``; may be empty.
        actions: names of the action's `D_a` numbers, e.g. ``("x", "y")``.
        init: names of `Episode.init`'s numbers, e.g. ``("x", "y", "theta")``.
        dt: seconds between two steps (the control period).
    """

    pose: Pose
    entities: tuple[str, ...]
    targets: tuple[str, ...]
    extras: tuple[str, ...]
    actions: tuple[str, ...]
    init: tuple[str, ...]
    dt: float

    def __post_init__(self) -> None:
        if self.pose not in _POSE_FIELDS:
            raise ValueError(f"layout.pose: expected 'SE2' or 'SE3', got {self.pose!r}")
        for field in ("entities", "targets", "extras", "actions", "init"):
            names = getattr(self, field)
            if not isinstance(names, tuple) or not all(isinstance(n, str) and n for n in names):
                raise ValueError(f"layout.{field}: expected a tuple of non-empty names, got {names!r}")
            if len(set(names)) != len(names):
                raise ValueError(f"layout.{field}: names must be unique, got {names!r}")
        if not self.actions:
            raise ValueError("layout.actions: expected at least one action name")
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"layout.dt: expected a positive number of seconds, got {self.dt!r}")

    @property
    def pose_dim(self) -> int:
        """Numbers per pose: 3 (SE(2)) or 7 (SE(3))."""
        return len(_POSE_FIELDS[self.pose])

    @property
    def point_dim(self) -> int:
        """Numbers per target point: 2 (SE(2)) or 3 (SE(3))."""
        return len(_POINT_FIELDS[self.pose])


@dataclass(frozen=True)
class DatasetMetadata:
    """The ``pst.dataset`` metadata record of a dataset.

    Attributes:
        task: the task (``--env``) name the episodes come from.
        params: the task's parameters when the episodes were recorded (JSON values).
        seed: the seed the episodes were collected with; None for human demonstrations.
        source: who produced the actions, e.g. ``scripted expert`` or ``teleop``.
        layout: the meaning of every number in the episodes.
        pst_version: the pst version that wrote the file.
        format_version: the dataset format's version.
    """

    task: str
    params: dict[str, Any]
    seed: int | None
    source: str
    layout: Layout
    pst_version: str
    format_version: int = FORMAT_VERSION


@dataclass(frozen=True)
class Dataset:
    """A dataset read back from a file: its episodes, in recorded order, and its metadata."""

    episodes: list[Episode]
    metadata: DatasetMetadata


def _checked(value: Any, shape: tuple[int, ...], where: str, expected: str) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{where}: expected a float array of shape {expected}") from err
    if array.size == 0 and array.shape == shape[: array.ndim] and 0 in shape:
        # A list keeps no trailing length when empty: T steps of no targets read as (T, 0).
        array = array.reshape(shape)
    if array.shape != shape:
        raise ValueError(f"{where}: expected shape {expected} = {shape}, got {array.shape}")
    if not np.isfinite(array).all():
        raise ValueError(f"{where}: contains non-finite values")
    return array


def _check_episode(episode: Episode, layout: Layout, where: str) -> tuple[tuple[np.ndarray, ...], str]:
    """The episode's arrays (ee, entities, targets, extras, actions, rewards, init) and its meta as JSON."""
    if not isinstance(episode, Episode):
        raise ValueError(f"{where}: expected a pst.data.episode.Episode, got {type(episode).__name__}")
    T = len(episode.actions)
    if T == 0:
        raise ValueError(f"{where}: an episode needs at least one step")
    P, Q = layout.pose_dim, layout.point_dim
    K, F, E, D, Di = (len(n) for n in (layout.entities, layout.targets, layout.extras, layout.actions, layout.init))
    arrays = (
        _checked(episode.obs.ee, (T, P), f"{where}.obs.ee", "(T, P)"),
        _checked(episode.obs.entities, (T, K, P), f"{where}.obs.entities", "(T, K, P)"),
        _checked(episode.obs.targets, (T, F, Q), f"{where}.obs.targets", "(T, F, Q)"),
        _checked(episode.obs.extras, (T, E), f"{where}.obs.extras", "(T, E)"),
        _checked(episode.actions, (T, D), f"{where}.actions", "(T, D_a)"),
        _checked(episode.rewards, (T,), f"{where}.rewards", "(T,)"),
        _checked(episode.init, (Di,), f"{where}.init", "(D_init,)"),
    )
    if not isinstance(episode.success, (bool, np.bool_)):
        raise ValueError(f"{where}.success: expected a bool, got {type(episode.success).__name__}")
    if not isinstance(episode.meta, Mapping):
        raise ValueError(f"{where}.meta: expected a JSON-serialisable dict, got {type(episode.meta).__name__}")
    return arrays, _dumps(dict(episode.meta), f"{where}.meta")


def _dumps(value: Any, where: str) -> str:
    try:
        return json.dumps(value, separators=(",", ":"), allow_nan=False)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{where}: not JSON-serialisable ({err})") from err


def _joined(arrays: list[np.ndarray], tail: tuple[int, ...]) -> np.ndarray:
    """The episodes' arrays end to end: one C-contiguous float64 array of shape (sum of T, *tail)."""
    # concatenate keeps the inputs' memory order (a broadcast input gives a Fortran-ordered result).
    return np.ascontiguousarray(np.concatenate(arrays)) if arrays else np.zeros((0, *tail))


def write_dataset(
    path: str | os.PathLike[str],
    episodes: Sequence[Episode],
    *,
    layout: Layout,
    task: str,
    params: Mapping[str, Any],
    seed: int | None,
    source: str,
) -> Path:
    """Write `episodes` to the MCAP file `path`, atomically (temp file + rename in its folder).

    Every episode is checked against `layout` before anything is written; on any failure
    `path` is left as it was and no temp file remains. Returns the path written.
    """
    path = Path(path)
    if not isinstance(layout, Layout):
        raise ValueError(f"layout: expected a pst.data.dataset.Layout, got {type(layout).__name__}")
    if seed is not None and (
        isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not -(2**63) <= seed < 2**63
    ):
        raise ValueError(f"seed: expected an int64 or None, got {seed!r}")
    checked = [_check_episode(e, layout, f"episodes[{i}]") for i, e in enumerate(episodes)]
    P, Q = layout.pose_dim, layout.point_dim
    K, F, E, D, Di = (len(n) for n in (layout.entities, layout.targets, layout.extras, layout.actions, layout.init))
    columns = [list(c) for c in zip(*(arrays for arrays, _ in checked))] or [[] for _ in range(7)]
    ee, entities, targets, extras, actions, rewards, init = columns
    arrays = _native.DatasetArrays(
        task=str(task),
        params_json=_dumps(dict(params), "params"),
        seed=None if seed is None else int(seed),
        source=str(source),
        pst_version=__version__,
        pose=layout.pose,
        entity_names=list(layout.entities),
        target_names=list(layout.targets),
        extra_names=list(layout.extras),
        action_names=list(layout.actions),
        init_names=list(layout.init),
        dt=float(layout.dt),
        lengths=np.array([len(a) for a in actions], dtype=np.int64),
        ee=_joined(ee, (P,)),
        entities=_joined(entities, (K, P)),
        targets=_joined(targets, (F, Q)),
        extras=_joined(extras, (E,)),
        actions=_joined(actions, (D,)),
        rewards=_joined(rewards, ()),
        init=np.array(init, dtype=np.float64).reshape(len(init), Di),
        success=np.array([bool(e.success) for e in episodes], dtype=bool),
        meta_json=[meta for _, meta in checked],
    )
    data = _native.dataset_write(arrays)
    return write_atomic(path, lambda stream: stream.write(data))


def read_dataset(path: str | os.PathLike[str]) -> Dataset:
    """Read a dataset written by `write_dataset`, checking every CRC, message and step.

    Episodes share their arrays' memory with the whole dataset's (views, one per episode).

    Raises:
        FileNotFoundError: `path` does not exist.
        DatasetError: `path` is truncated, corrupt, or not a pst dataset (the message names it
            and says what is wrong).
    """
    path = Path(path)
    raw = _native.dataset_read(path.read_bytes(), str(path))
    layout = Layout(
        pose=raw.pose,  # type: ignore[arg-type]
        entities=tuple(raw.entity_names),
        targets=tuple(raw.target_names),
        extras=tuple(raw.extra_names),
        actions=tuple(raw.action_names),
        init=tuple(raw.init_names),
        dt=raw.dt,
    )
    metadata = DatasetMetadata(
        task=raw.task,
        params=json.loads(raw.params_json),
        seed=raw.seed,
        source=raw.source,
        layout=layout,
        pst_version=raw.pst_version,
        format_version=raw.format_version,
    )
    bounds = np.cumsum(raw.lengths)[:-1]
    ee, entities, targets, extras, actions, rewards = (
        np.split(a, bounds) for a in (raw.ee, raw.entities, raw.targets, raw.extras, raw.actions, raw.rewards)
    )
    episodes = [
        Episode(
            obs=Observation(ee=e, entities=k, targets=f, extras=x),
            actions=a,
            rewards=r,
            init=i,
            success=bool(s),
            meta=json.loads(m),
        )
        for e, k, f, x, a, r, i, s, m in zip(
            ee, entities, targets, extras, actions, rewards, raw.init, raw.success, raw.meta_json
        )
    ]
    return Dataset(episodes=episodes, metadata=metadata)
