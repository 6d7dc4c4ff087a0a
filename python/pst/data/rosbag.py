"""ROS 2 bags (MCAP storage, the rosbag2 default) into pst datasets: `pst import rosbag`.

A bag holds streams of timestamped poses at their own rates; a pst dataset holds episodes of
steps at one control rate. The import:

1. **Checks** each MCAP file whole before decoding any of it: its framing (a truncated or empty
   file is named as such), its data-section, summary and attachment CRCs, then every chunk's CRC
   as it is read; a damaged file is one ValueError naming it (`mcap`'s own reader checks chunks
   only when asked, and never the summary). A CRC its writer left 0 was not computed and cannot
   be checked (mcap's Python writer computes no data-section CRC).
2. **Reads** the named topics with `mcap-ros2-support`'s decoder (the bag's own message
   definitions, CDR): ``geometry_msgs/msg/PoseStamped``, ``geometry_msgs/msg/TransformStamped``,
   ``tf2_msgs/msg/TFMessage`` (one child frame of it: ``TOPIC:CHILD_FRAME``, e.g. ``/tf:tool0``) and
   ``sensor_msgs/msg/JointState`` (one joint: ``TOPIC:JOINT``; the first joint without it). Each
   sample's time is its header stamp (``sec + nanosec``); ROS quaternions ``x, y, z, w`` become
   pst's ``qw, qx, qy, qz``.
3. **Splits episodes** where any stream has a gap longer than `gap_periods` control periods
   (the recording paused), and, with an episode topic, at the log time of each of its messages
   (a message marks an episode's start; its type does not matter).
4. **Resamples** each episode onto the control grid ``t0 + k · dt``, from the latest first sample
   to the earliest last sample of all streams, so every value is interpolated between two real
   samples, never extrapolated: positions and joint values linearly, quaternions by SLERP (the
   shorter arc). A stream sampled slower than the control rate is interpolated too; one with a
   gap longer than `gap_periods` periods has already ended the episode.
5. **Builds steps.** The observation is the EE pose, each entity's pose, each target's point (a
   topic's position, or a fixed point) and the gripper joint (extra ``gripper``). The action is,
   with ``--action-from ee``, the EE pose of the next step (what a position-controlled arm was
   commanded to reach; an episode's last grid point has no next step and only ends it), or with
   a topic, that pose topic resampled at the step; the gripper's next value follows it.

Poses are SE(3): ``x, y, z, qw, qx, qy, qz`` in the bag's frames and units (metres). Rewards are
0 and ``success`` False: a bag does not say; `init` is the first entity's first pose.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pst.data.dataset import _POSE_FIELDS, Dataset, DatasetMetadata, Layout
from pst.data.episode import Episode
from pst.transforms.observation import Observation

POSE_TYPES = ("geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/TransformStamped", "tf2_msgs/msg/TFMessage")
JOINT_TYPES = ("sensor_msgs/msg/JointState",)
DEFAULT_GAP_PERIODS = 5.0
"""Default episode split: a stream silent for longer than this many control periods."""


@dataclass(frozen=True)
class Source:
    """A stream of the bag: a topic and, for TF or joint states, which frame or joint of it."""

    topic: str
    select: str | None = None

    @classmethod
    def parse(cls, text: str, what: str) -> Source:
        topic, _, select = text.partition(":")
        if not topic.startswith("/"):
            raise ValueError(f"{what}: expected a topic such as /robot/ee_pose or /tf:tool0, got {text!r}")
        return cls(topic, select or None)

    def __str__(self) -> str:
        return self.topic + (f":{self.select}" if self.select else "")


@dataclass(frozen=True)
class RosbagImport:
    """What to take from a bag and how to step it.

    Attributes:
        ee: the end-effector pose stream.
        entities: `(name, stream)` of each moving object's pose, in the layout's order.
        targets: `(name, stream or fixed (x, y, z))` of each task point.
        gripper: the gripper joint stream (the extra and the action's last number), or None.
        action_from: `ee` (the next step's EE pose) or a pose stream of commanded poses.
        rate: the control rate, Hz; `dt = 1 / rate`.
        gap_periods: a stream silent for longer than this many control periods ends an episode.
        episode_topic: a topic whose every message starts an episode, or None.
        task: the dataset's task name (a registered task makes `train.py --data` evaluate).
    """

    ee: Source
    entities: tuple[tuple[str, Source], ...] = ()
    targets: tuple[tuple[str, Source | tuple[float, float, float]], ...] = ()
    gripper: Source | None = None
    action_from: Source | None = None
    rate: float = 10.0
    gap_periods: float = DEFAULT_GAP_PERIODS
    episode_topic: str | None = None
    task: str = "rosbag"

    def __post_init__(self) -> None:
        if not (np.isfinite(self.rate) and self.rate > 0):
            raise ValueError(f"--rate: expected a positive number of Hz, got {self.rate!r}")
        if not (np.isfinite(self.gap_periods) and self.gap_periods >= 1):
            raise ValueError(f"--gap: expected at least 1 control period, got {self.gap_periods!r}")
        names = [n for n, _ in self.entities] + [n for n, _ in self.targets]
        if len(set(names)) != len(names) or "ee" in names:
            raise ValueError(f"--entity/--target: names must be unique and not 'ee', got {names}")

    @property
    def dt(self) -> float:
        return 1.0 / self.rate


class _Stream:
    """Samples of one stream: times `(N,)` in seconds after the bag's `origin_ns`, increasing,
    and values `(N, D)`."""

    def __init__(self, source: Source, times_ns: list[int], values: list[list[float]], kind: str, origin_ns: int):
        order = np.argsort(times_ns, kind="stable")
        self.source, self.kind = source, kind
        self.times = (np.asarray(times_ns, dtype=np.int64) - origin_ns)[order] * 1e-9
        self.values = np.asarray(values, dtype=np.float64).reshape(len(times_ns), -1)[order]
        if len(self.times) < 2:
            raise ValueError(f"{source}: {len(self.times)} sample(s) in the bag; need at least 2 to interpolate")

    def at(self, grid: np.ndarray) -> np.ndarray:
        """Values at `grid` times (inside the samples' span): linear, SLERP for pose quaternions."""
        i = np.clip(np.searchsorted(self.times, grid, side="right") - 1, 0, len(self.times) - 2)
        t0, t1 = self.times[i], self.times[i + 1]
        w = np.where(t1 > t0, (grid - t0) / np.where(t1 > t0, t1 - t0, 1.0), 0.0)[:, None]
        a, b = self.values[i], self.values[i + 1]
        out = a + w * (b - a)
        if self.kind == "pose":
            out[:, 3:] = _slerp(a[:, 3:], b[:, 3:], w[:, 0])
        return out


def _slerp(q0: np.ndarray, q1: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Unit quaternions `(N, 4)` a fraction `w (N,)` of the shorter arc from `q0` to `q1`, qw >= 0."""
    q0 = q0 / np.linalg.norm(q0, axis=1, keepdims=True)
    q1 = q1 / np.linalg.norm(q1, axis=1, keepdims=True)
    dot = np.einsum("ij,ij->i", q0, q1)
    q1 = np.where(dot[:, None] < 0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin = np.sin(theta)
    # Nearly equal quaternions: the linear blend is exact to rounding and avoids 0 / 0.
    close = sin < 1e-9
    s0 = np.where(close, 1.0 - w, np.sin((1.0 - w) * theta) / np.where(close, 1.0, sin))
    s1 = np.where(close, w, np.sin(w * theta) / np.where(close, 1.0, sin))
    q = s0[:, None] * q0 + s1[:, None] * q1
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return np.where(q[:, :1] < 0, -q, q)


def _stamp(header: Any) -> int:
    """The header's stamp in integer nanoseconds: seconds since the epoch in a float64 would
    keep only about 0.2 µs of it."""
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _pose(position: Any, orientation: Any) -> list[float]:
    return [position.x, position.y, position.z, orientation.w, orientation.x, orientation.y, orientation.z]


def _bag_files(bag: Path) -> list[Path]:
    """The MCAP files of a bag: the file itself, or a rosbag2 folder's ``*.mcap`` in order."""
    if bag.is_dir():
        files = sorted(bag.glob("*.mcap"))
        if not files:
            raise ValueError(f"BAG: {bag} holds no .mcap file; record with `ros2 bag record -s mcap`")
        return files
    if not bag.is_file():
        raise FileNotFoundError(2, "No such file or directory", str(bag))
    return [bag]


MCAP_MAGIC = b"\x89MCAP0\r\n"
_FOOTER, _DATA_END, _ATTACHMENT = 0x02, 0x0F, 0x09


def _damaged(path: Path, what: str) -> ValueError:
    return ValueError(f"BAG: {path} is damaged: {what}; nothing was imported")


def _check_file(path: Path) -> None:
    """Refuse a file that is not a complete MCAP, or whose data, summary or attachment CRC does
    not match its bytes, before any of it is decoded (a chunk's CRC is checked as it is read).

    The records are walked by their lengths, checked against the file's size, then the data
    section (every byte before DataEnd) is hashed: a flipped length or compression field is
    caught here, not met as a decoder error or a huge allocation."""
    import struct
    import zlib

    size = path.stat().st_size
    if size == 0:
        raise ValueError(f"BAG: {path} is empty (0 bytes), not an MCAP file")
    with open(path, "rb") as f:
        head = f.read(len(MCAP_MAGIC))
        if head != MCAP_MAGIC:
            if head.startswith(b"SQLite"):
                hint = "a rosbag2 SQLite bag: convert it with `ros2 bag convert` to MCAP storage"
            else:
                hint = "record with `ros2 bag record -s mcap`"
            if MCAP_MAGIC.startswith(head):
                raise ValueError(f"BAG: {path} is truncated: {size} bytes, not even the MCAP header")
            raise ValueError(f"BAG: {path} is not an MCAP file (it starts with {head[:8]!r}); {hint}")
        pos, data_end, footer = len(MCAP_MAGIC), None, None
        attachments: list[tuple[int, int]] = []
        while footer is None:
            f.seek(pos)
            header = f.read(9)
            if len(header) < 9:
                break
            opcode, length = struct.unpack("<BQ", header)
            if length > size - pos - 9:
                break
            if opcode == _DATA_END:
                data_end = pos
            elif opcode == _ATTACHMENT:
                if length < 4:
                    raise _damaged(path, f"its attachment at byte {pos} is {length} bytes, too short for its CRC")
                attachments.append((pos, length))
            elif opcode == _FOOTER:
                footer = pos
            pos += 9 + length
        if footer is None or data_end is None or size - pos != len(MCAP_MAGIC):
            raise ValueError(
                f"BAG: {path} is truncated or damaged: no complete MCAP record at byte {pos} of {size} "
                "(a recording cut off before it was closed?); `mcap recover` salvages what it holds"
            )
        f.seek(size - len(MCAP_MAGIC))
        if f.read() != MCAP_MAGIC:
            raise _damaged(path, "its closing magic bytes are wrong")

        def crc_of(start: int, end: int) -> int:
            f.seek(start)
            crc, left = 0, end - start
            while left > 0:
                block = f.read(min(left, 1 << 20))
                crc, left = zlib.crc32(block, crc), left - len(block)
            return crc

        f.seek(data_end + 9)
        (stored,) = struct.unpack("<I", f.read(4))
        if stored and crc_of(0, data_end) != stored:
            raise _damaged(path, "its data section's CRC does not match")
        f.seek(footer + 9)
        summary_start, _, stored = struct.unpack("<QQI", f.read(20))
        if not (summary_start == 0 or data_end < summary_start <= footer):
            raise _damaged(path, f"its footer points the summary at byte {summary_start}")
        if stored and crc_of(summary_start or footer, footer + 9 + 16) != stored:
            raise _damaged(path, "its summary section's CRC does not match")
        for at, length in attachments:
            f.seek(at + 9 + length - 4)
            (stored,) = struct.unpack("<I", f.read(4))
            if stored and crc_of(at + 9, at + 9 + length - 4) != stored:
                raise _damaged(path, f"the CRC of its attachment at byte {at} does not match")


def _messages(path: Path, topics: set[str]) -> Iterator[tuple[Any, Any, Any]]:
    """`(schema, channel, message)` of every message on `topics` in the MCAP file `path`, in
    file order, every chunk's CRC checked as it is read; a record the reader cannot parse is a
    ValueError naming the file."""
    from mcap.reader import NonSeekingReader

    _check_file(path)
    with open(path, "rb") as stream:
        messages = NonSeekingReader(stream, validate_crcs=True).iter_messages(topics=topics, log_time_order=False)
        while True:
            try:
                item = next(messages)
            except StopIteration:
                return
            except Exception as err:  # the reader's errors have no common base (mcap, zstd, lz4, struct)
                raise _damaged(path, f"{type(err).__name__}: {err}") from None
            yield item


def _read_streams(
    bag: Path, sources: list[Source], episode_topic: str | None
) -> tuple[dict[Source, _Stream], list[float], int]:
    """The streams, the episode topic's message times (s after the origin), the origin (ns)."""
    from mcap_ros2.decoder import DecoderFactory

    topics = {s.topic for s in sources}
    samples: dict[Source, tuple[list[int], list[list[float]]]] = {s: ([], []) for s in sources}
    kinds: dict[Source, str] = {}
    types: dict[str, str] = {}
    starts: list[int] = []
    for path in _bag_files(bag):
        # Schema ids are per file: a decoder cached under one file's id is wrong in the next.
        decoders = DecoderFactory()
        for schema, channel, message in _messages(path, topics | ({episode_topic} if episode_topic else set())):
            if channel.topic == episode_topic:
                starts.append(message.log_time)
            if channel.topic not in topics:
                continue
            try:
                decode = decoders.decoder_for(channel.message_encoding, schema)
                msg = None if decode is None else decode(message.data)
            except Exception as err:  # the CDR decoder's errors have no common base either
                raise _damaged(
                    path, f"a message on {channel.topic} at log time {message.log_time} ns cannot be decoded ({err})"
                ) from None
            if msg is None:
                raise ValueError(
                    f"{channel.topic}: messages encoded as {channel.message_encoding!r} in {path}; "
                    "pst reads ROS 2 messages (CDR with a ros2msg schema)"
                )
            types[channel.topic] = schema.name
            for source in (s for s in sources if s.topic == channel.topic):
                kinds[source] = _append(source, schema.name, msg, *samples[source])
    missing = sorted(t for t in topics if t not in types)
    if missing:
        raise ValueError(f"BAG: {bag} has no messages on {', '.join(missing)}")
    if episode_topic is not None and not starts:
        raise ValueError(f"--episode-topic: {bag} has no messages on {episode_topic}")
    for source in sources:
        if not samples[source][0]:
            raise ValueError(f"{source}: no sample of frame or joint {source.select!r} on {source.topic} in {bag}")
    origin = min(min(samples[s][0]) for s in sources)
    streams = {s: _Stream(s, *samples[s], kinds[s], origin) for s in sources}
    return streams, sorted(1e-9 * (t - origin) for t in starts), origin


def _append(source: Source, type_name: str, msg: Any, times: list[int], values: list[list[float]]) -> str:
    """Add `msg`'s sample for `source` (if it has one); returns the stream's kind."""
    if type_name == "geometry_msgs/msg/PoseStamped":
        times.append(_stamp(msg.header))
        values.append(_pose(msg.pose.position, msg.pose.orientation))
        return "pose"
    if type_name in ("geometry_msgs/msg/TransformStamped", "tf2_msgs/msg/TFMessage"):
        transforms = msg.transforms if type_name == "tf2_msgs/msg/TFMessage" else [msg]
        if type_name == "tf2_msgs/msg/TFMessage" and source.select is None:
            raise ValueError(f"{source}: a TFMessage topic needs a child frame, e.g. {source.topic}:tool0")
        for tf in transforms:
            if source.select is None or tf.child_frame_id == source.select:
                times.append(_stamp(tf.header))
                values.append(_pose(tf.transform.translation, tf.transform.rotation))
        return "pose"
    if type_name == "sensor_msgs/msg/JointState":
        names = list(msg.name)
        if source.select is None:
            index = 0
        elif source.select in names:
            index = names.index(source.select)
        else:
            return "joint"
        if index < len(msg.position):
            times.append(_stamp(msg.header))
            values.append([msg.position[index]])
        return "joint"
    raise ValueError(f"{source.topic}: messages of type {type_name}; pst reads {', '.join(POSE_TYPES + JOINT_TYPES)}")


def _episode_spans(streams: list[_Stream], gap_s: float, starts: list[float]) -> list[tuple[float, float]]:
    """`(start, end)` of each episode: split at every gap of any stream and at each episode start."""
    first = max(s.times[0] for s in streams)
    last = min(s.times[-1] for s in streams)
    cuts = sorted(
        [(t0, t1) for s in streams for t0, t1 in zip(s.times[:-1], s.times[1:]) if t1 - t0 > gap_s]
        + [(t, t) for t in starts]
    )
    spans, start = [], first
    for hole_start, hole_end in cuts:
        if hole_start > start:
            spans.append((start, min(hole_start, last)))
        start = max(start, hole_end)
    spans.append((start, last))
    return [(a, b) for a, b in spans if b > a]


def import_rosbag(bag: str | os.PathLike[str], spec: RosbagImport) -> Dataset:
    """The episodes of `bag` (a ROS 2 ``.mcap`` or a rosbag2 folder) as `spec` takes them (see
    the module docstring); raises ValueError naming the topic or flag that does not fit."""
    bag = Path(bag)
    pose_sources = [spec.ee, *(s for _, s in spec.entities)]
    pose_sources += [s for _, s in spec.targets if isinstance(s, Source)]
    if spec.action_from is not None:
        pose_sources.append(spec.action_from)
    sources = list(dict.fromkeys(pose_sources + ([spec.gripper] if spec.gripper else [])))
    streams, starts, origin = _read_streams(bag, sources, spec.episode_topic)
    for source in pose_sources:
        if streams[source].kind != "pose":
            raise ValueError(f"{source}: a JointState topic cannot give a pose; use a pose or TF topic")
    if spec.gripper is not None and streams[spec.gripper].kind != "joint":
        raise ValueError(f"--gripper: {spec.gripper} is not a sensor_msgs/msg/JointState topic")

    dt = spec.dt
    episodes = []
    for start, end in _episode_spans(list(streams.values()), spec.gap_periods * dt, starts):
        # The episode's streams, clipped to it: grid points lie between two of its own samples.
        # A grid point a millionth of a period past the end is the end, not beyond it.
        grid = start + dt * np.arange(int(np.floor((end - start) / dt + 1e-6)) + 1)
        T = len(grid) - 1 if spec.action_from is None else len(grid)
        if T < 1:
            continue
        ee_all = streams[spec.ee].at(grid)
        poses = [streams[s].at(grid[:T]) for _, s in spec.entities]
        entities = np.stack(poses, axis=1) if poses else np.zeros((T, 0, 7))
        points = [
            streams[s].at(grid[:T])[:, :3] if isinstance(s, Source) else np.tile(np.asarray(s, float), (T, 1))
            for _, s in spec.targets
        ]
        targets = np.stack(points, axis=1) if points else np.zeros((T, 0, 3))
        gripper = streams[spec.gripper].at(grid) if spec.gripper else np.zeros((len(grid), 0))
        if spec.action_from is None:
            command = ee_all[1:]
        else:
            command = streams[spec.action_from].at(grid)
        # The gripper's next value; at an episode's last step (topic actions) its current one.
        next_gripper = np.concatenate([gripper[1:], gripper[-1:]])[:T]
        episodes.append(
            Episode(
                obs=Observation(ee=ee_all[:T], entities=entities, targets=targets, extras=gripper[:T]),
                actions=np.concatenate([command[:T], next_gripper], axis=1),
                rewards=np.zeros(T),
                init=entities[0, 0] if spec.entities else np.zeros(0),
                success=False,
                meta={"bag": bag.name, "start_ns": origin + round(1e9 * grid[0])},
            )
        )
    if not episodes:
        raise ValueError(
            f"BAG: {bag} gives no episode of at least 2 control periods: its streams "
            f"{', '.join(str(s) for s in sources)} never overlap for that long without a gap"
        )
    pose = _POSE_FIELDS["SE3"]
    layout = Layout(
        pose="SE3",
        entities=tuple(n for n, _ in spec.entities),
        targets=tuple(n for n, _ in spec.targets),
        extras=("gripper",) if spec.gripper else (),
        actions=pose + (("gripper",) if spec.gripper else ()),
        init=pose if spec.entities else (),
        dt=dt,
    )
    params = {
        "bag": str(bag),
        "ee": str(spec.ee),
        "entities": {n: str(s) for n, s in spec.entities},
        "targets": {n: str(s) if isinstance(s, Source) else list(s) for n, s in spec.targets},
        "gripper": None if spec.gripper is None else str(spec.gripper),
        "action_from": "ee" if spec.action_from is None else str(spec.action_from),
        "rate": spec.rate,
        "gap_periods": spec.gap_periods,
        "episode_topic": spec.episode_topic,
    }
    from pst import __version__

    metadata = DatasetMetadata(
        task=spec.task, params=params, seed=None, source="rosbag", layout=layout, pst_version=__version__
    )
    return Dataset(episodes=episodes, metadata=metadata)
