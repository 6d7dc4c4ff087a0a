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
"""

from __future__ import annotations

import io
import json
import os
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from mcap.records import Channel, Footer, Header, Message, Metadata
from mcap.stream_reader import StreamReader
from mcap.writer import MCAP0_MAGIC, CompressionType, Writer

from pst import __version__
from pst.data.episode import Episode
from pst.fileio import write_atomic
from pst.transforms.observation import Observation

FORMAT_VERSION = 1
METADATA_NAME = "pst.dataset"
STEP_TOPIC = "/pst/step"
EPISODE_TOPIC = "/pst/episode"
PROFILE = "pst"

Pose = Literal["SE2", "SE3"]

POSE_CONVENTION = "SE(2): x, y, theta (rad); SE(3): x, y, z, qw, qx, qy, qz (Hamilton, scalar first)"
_POSE_FIELDS: dict[str, tuple[str, ...]] = {
    "SE2": ("x", "y", "theta"),
    "SE3": ("x", "y", "z", "qw", "qx", "qy", "qz"),
}
_POINT_FIELDS: dict[str, tuple[str, ...]] = {"SE2": ("x", "y"), "SE3": ("x", "y", "z")}
# Layout field -> metadata key prefix.
_NAME_KEYS = (("entities", "entity"), ("targets", "target"), ("extras", "extra"), ("actions", "action"), ("init", "init"))


class DatasetError(ValueError):
    """A file that is not a readable pst dataset (truncated, corrupt, or another kind of MCAP)."""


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


def _array_schema(titles: Sequence[str], description: str) -> dict[str, Any]:
    return {
        "type": "array",
        "description": description,
        "prefixItems": [{"title": t, "type": "number"} for t in titles],
        "items": False,
        "minItems": len(titles),
        "maxItems": len(titles),
    }


def _named_schema(names: Sequence[str], value: dict[str, Any], description: str) -> dict[str, Any]:
    return {
        "type": "object",
        "description": description,
        "properties": {n: value for n in names},
        "required": list(names),
        "additionalProperties": False,
    }


def _step_schema(layout: Layout) -> dict[str, Any]:
    pose, point = _POSE_FIELDS[layout.pose], _POINT_FIELDS[layout.pose]
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "pst.Step",
        "description": "One env step of a structured world-frame episode. " + POSE_CONVENTION,
        "type": "object",
        "properties": {
            "episode": {"type": "integer", "minimum": 0, "description": "episode index in the dataset"},
            "step": {"type": "integer", "minimum": 0, "description": "step index in the episode"},
            "ee": _array_schema(pose, "end-effector pose, world frame"),
            "entities": _named_schema(layout.entities, _array_schema(pose, "pose"), "entity poses, world frame"),
            "targets": _named_schema(layout.targets, _array_schema(point, "point"), "fixed task points, world frame"),
            "extras": _named_schema(layout.extras, {"type": "number"}, "scalars no transform touches"),
            "action": _array_schema(layout.actions, "world-frame action taken at this step"),
            "reward": {"type": "number", "description": "reward after this step"},
        },
        "required": ["episode", "step", "ee", "entities", "targets", "extras", "action", "reward"],
        "additionalProperties": False,
    }


def _episode_schema(layout: Layout) -> dict[str, Any]:
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "pst.Episode",
        "description": "Summary of one episode, logged after its last step.",
        "type": "object",
        "properties": {
            "episode": {"type": "integer", "minimum": 0},
            "length": {"type": "integer", "minimum": 1, "description": "number of steps"},
            "init": _array_schema(layout.init, "initial object pose the episode was reset to"),
            "success": {"type": "boolean"},
            "meta": {"type": "object", "description": "free-form per-episode facts"},
        },
        "required": ["episode", "length", "init", "success", "meta"],
        "additionalProperties": False,
    }


def _checked(value: Any, shape: tuple[int, ...], where: str, expected: str) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{where}: expected a float array of shape {expected}") from err
    if array.size == 0 and array.shape == shape[: array.ndim] and 0 in shape:
        # JSON keeps no trailing length of an empty list: T steps of no targets read as (T, 0).
        array = array.reshape(shape)
    if array.shape != shape:
        raise ValueError(f"{where}: expected shape {expected} = {shape}, got {array.shape}")
    if not np.isfinite(array).all():
        raise ValueError(f"{where}: contains non-finite values")
    return array


def _check_episode(episode: Episode, layout: Layout, where: str) -> tuple[np.ndarray, ...]:
    if not isinstance(episode, Episode):
        raise ValueError(f"{where}: expected a pst.data.episode.Episode, got {type(episode).__name__}")
    T = len(episode.actions)
    if T == 0:
        raise ValueError(f"{where}: an episode needs at least one step")
    P, Q = layout.pose_dim, layout.point_dim
    K, F, E, D, I = (len(n) for n in (layout.entities, layout.targets, layout.extras, layout.actions, layout.init))
    arrays = (
        _checked(episode.obs.ee, (T, P), f"{where}.obs.ee", "(T, P)"),
        _checked(episode.obs.entities, (T, K, P), f"{where}.obs.entities", "(T, K, P)"),
        _checked(episode.obs.targets, (T, F, Q), f"{where}.obs.targets", "(T, F, Q)"),
        _checked(episode.obs.extras, (T, E), f"{where}.obs.extras", "(T, E)"),
        _checked(episode.actions, (T, D), f"{where}.actions", "(T, D_a)"),
        _checked(episode.rewards, (T,), f"{where}.rewards", "(T,)"),
        _checked(episode.init, (I,), f"{where}.init", "(D_init,)"),
    )
    if not isinstance(episode.success, (bool, np.bool_)):
        raise ValueError(f"{where}.success: expected a bool, got {type(episode.success).__name__}")
    if not isinstance(episode.meta, Mapping):
        raise ValueError(f"{where}.meta: expected a JSON-serialisable dict, got {type(episode.meta).__name__}")
    _dumps(dict(episode.meta), f"{where}.meta")
    return arrays


def _dumps(value: Any, where: str) -> bytes:
    try:
        return json.dumps(value, separators=(",", ":"), allow_nan=False).encode()
    except (TypeError, ValueError) as err:
        raise ValueError(f"{where}: not JSON-serialisable ({err})") from err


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
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))):
        raise ValueError(f"seed: expected an int or None, got {seed!r}")
    checked = [_check_episode(e, layout, f"episodes[{i}]") for i, e in enumerate(episodes)]
    record = {
        "format_version": str(FORMAT_VERSION),
        "task": str(task),
        "params": _dumps(dict(params), "params").decode(),
        "seed": json.dumps(None if seed is None else int(seed)),
        "source": str(source),
        "pst_version": __version__,
        "n_episodes": str(len(checked)),
        "pose": layout.pose,
        "pose_convention": POSE_CONVENTION,
        "dt": repr(float(layout.dt)),
        **{f"{key}_names": json.dumps(list(getattr(layout, field))) for field, key in _NAME_KEYS},
    }

    episode_summaries = [(bool(e.success), dict(e.meta)) for e in episodes]
    return write_atomic(path, lambda stream: _write_mcap(stream, checked, episode_summaries, layout, record))


def _write_mcap(
    stream: Any,
    checked: list[tuple[np.ndarray, ...]],
    summaries: list[tuple[bool, dict[str, Any]]],
    layout: Layout,
    record: dict[str, str],
) -> None:
    # Data CRCs cost little and let the reader reject any flipped byte, not only those in chunks.
    writer = Writer(stream, compression=CompressionType.ZSTD, enable_crcs=True, enable_data_crcs=True)
    writer.start(profile=PROFILE, library=f"pst {__version__}")
    step_channel = writer.register_channel(
        STEP_TOPIC, "json", writer.register_schema("pst.Step", "jsonschema", json.dumps(_step_schema(layout)).encode())
    )
    episode_channel = writer.register_channel(
        EPISODE_TOPIC,
        "json",
        writer.register_schema("pst.Episode", "jsonschema", json.dumps(_episode_schema(layout)).encode()),
    )
    dumps = json.JSONEncoder(separators=(",", ":"), allow_nan=False).encode
    dt_ns = float(layout.dt) * 1e9
    tick = 0
    for index, (arrays, (success, meta)) in enumerate(zip(checked, summaries)):
        # tolist() yields Python floats, whose repr is the shortest exact decimal.
        ee, entities, targets, extras, actions, rewards, init = (a.tolist() for a in arrays)
        for t in range(len(actions)):
            time = round(tick * dt_ns)
            message = {
                "episode": index,
                "step": t,
                "ee": ee[t],
                "entities": dict(zip(layout.entities, entities[t])),
                "targets": dict(zip(layout.targets, targets[t])),
                "extras": dict(zip(layout.extras, extras[t])),
                "action": actions[t],
                "reward": rewards[t],
            }
            writer.add_message(step_channel, log_time=time, data=dumps(message).encode(), publish_time=time, sequence=tick)
            tick += 1
        time = round(tick * dt_ns)
        summary = {"episode": index, "length": len(actions), "init": init, "success": success, "meta": meta}
        writer.add_message(episode_channel, log_time=time, data=dumps(summary).encode(), publish_time=time, sequence=index)
    writer.add_metadata(METADATA_NAME, record)
    writer.finish()


def read_dataset(path: str | os.PathLike[str]) -> Dataset:
    """Read a dataset written by `write_dataset`, checking every CRC and every shape.

    Raises:
        FileNotFoundError: `path` does not exist.
        DatasetError: `path` is truncated, corrupt, or not a pst dataset (the message names it).
    """
    path = Path(path)
    with open(path, "rb") as stream:
        try:
            return _read(stream, path)
        except DatasetError:
            raise
        except Exception as err:
            # The mcap and zstd readers raise many types on damaged input; the user needs one.
            raise DatasetError(f"{path}: not a readable pst dataset ({type(err).__name__}: {err})") from err


def _read(stream: Any, path: Path) -> Dataset:
    data = stream.read()
    topics: dict[int, str] = {}
    raw: dict[str, list[bytes]] = {STEP_TOPIC: [], EPISODE_TOPIC: []}
    record: dict[str, str] | None = None
    for rec in StreamReader(io.BytesIO(data), validate_crcs=True).records:
        if isinstance(rec, Message):
            topic = topics.get(rec.channel_id)
            if topic in raw:
                raw[topic].append(rec.data)
        elif isinstance(rec, Channel):
            topics[rec.id] = rec.topic
        elif isinstance(rec, Metadata) and rec.name == METADATA_NAME:
            record = dict(rec.metadata)
        elif isinstance(rec, Header) and rec.profile != PROFILE:
            raise DatasetError(f"{path}: not a pst dataset (MCAP profile {rec.profile!r}, expected {PROFILE!r})")
        elif isinstance(rec, Footer):
            _check_summary_crc(data, rec, path)
    if record is None:
        raise DatasetError(f"{path}: not a pst dataset (no {METADATA_NAME!r} metadata record)")
    metadata = _parse_metadata(record, path)
    layout = metadata.layout

    summaries = sorted((json.loads(d) for d in raw[EPISODE_TOPIC]), key=lambda m: m["episode"])
    n_episodes = int(record["n_episodes"])
    if [m["episode"] for m in summaries] != list(range(n_episodes)):
        raise DatasetError(f"{path}: expected episode records 0..{n_episodes - 1}, found {len(summaries)}")
    steps: list[list[dict[str, Any]]] = [[] for _ in range(n_episodes)]
    for data in raw[STEP_TOPIC]:
        message = json.loads(data)
        steps[message["episode"]].append(message)

    episodes = []
    for summary, messages in zip(summaries, steps):
        where = f"{path}: episode {summary['episode']}"
        messages.sort(key=lambda m: m["step"])
        if [m["step"] for m in messages] != list(range(summary["length"])):
            raise DatasetError(f"{where}: expected steps 0..{summary['length'] - 1}, found {len(messages)}")
        T, P, Q = len(messages), layout.pose_dim, layout.point_dim
        K, F, E, D, I = (len(n) for n in (layout.entities, layout.targets, layout.extras, layout.actions, layout.init))
        obs = Observation(
            ee=_checked([m["ee"] for m in messages], (T, P), f"{where} ee", "(T, P)"),
            entities=_checked(
                [[m["entities"][n] for n in layout.entities] for m in messages], (T, K, P), f"{where} entities", "(T, K, P)"
            ),
            targets=_checked(
                [[m["targets"][n] for n in layout.targets] for m in messages], (T, F, Q), f"{where} targets", "(T, F, Q)"
            ),
            extras=_checked(
                [[m["extras"][n] for n in layout.extras] for m in messages], (T, E), f"{where} extras", "(T, E)"
            ),
        )
        if not isinstance(summary["success"], bool) or not isinstance(summary["meta"], dict):
            raise DatasetError(f"{where}: success must be a bool and meta an object")
        episodes.append(
            Episode(
                obs=obs,
                actions=_checked([m["action"] for m in messages], (T, D), f"{where} action", "(T, D_a)"),
                rewards=_checked([m["reward"] for m in messages], (T,), f"{where} reward", "(T,)"),
                init=_checked(summary["init"], (I,), f"{where} init", "(D_init,)"),
                success=summary["success"],
                meta=summary["meta"],
            )
        )
    return Dataset(episodes=episodes, metadata=metadata)


def _check_summary_crc(data: bytes, footer: Footer, path: Path) -> None:
    # The stream reader checks the data section only; the summary (indices other readers seek
    # with) has its own CRC, over its start up to the footer's summary_crc field.
    crc_end = len(data) - len(MCAP0_MAGIC) - 4
    if footer.summary_start and footer.summary_crc and zlib.crc32(data[footer.summary_start : crc_end]) != footer.summary_crc:
        raise DatasetError(f"{path}: summary section CRC mismatch (corrupt file)")


def _parse_metadata(record: dict[str, str], path: Path) -> DatasetMetadata:
    version = int(record["format_version"])
    if version > FORMAT_VERSION:
        raise DatasetError(
            f"{path}: dataset format version {version} is newer than this pst reads ({FORMAT_VERSION}); upgrade pst"
        )
    names = {field: tuple(json.loads(record[f"{key}_names"])) for field, key in _NAME_KEYS}
    layout = Layout(pose=record["pose"], dt=float(record["dt"]), **names)  # type: ignore[arg-type]
    seed = json.loads(record["seed"])
    return DatasetMetadata(
        task=record["task"],
        params=json.loads(record["params"]),
        seed=seed,
        source=record["source"],
        layout=layout,
        pst_version=record["pst_version"],
        format_version=version,
    )
