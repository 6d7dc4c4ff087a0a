"""The `pst import` and `pst export` commands: other formats into pst datasets and out of them.

    pst export lerobot DATASET.mcap DIR          a LeRobotDataset v3.0 folder (pst.data.lerobot)
    pst import lerobot DIR --out DATASET.mcap [--column FEATURE=NAME ...]
    pst import rosbag BAG --ee TOPIC [--entity NAME=TOPIC] ... --rate HZ --out DATASET.mcap   (pst.data.rosbag)

Each format's module does the work (pst.data.lerobot, pst.data.rosbag); this one declares the
command lines. pyarrow and the ROS 2 decoders are imported only when their command runs.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pst.data.rosbag import DEFAULT_GAP_PERIODS, RosbagImport, Source
from pst.fileio import refuse_input_as_output

if TYPE_CHECKING:
    from pst.data.dataset import Dataset


def _print_written(path: Path, n_episodes: int, n_steps: int) -> None:
    print(f"wrote {path}: {n_episodes} episodes, {n_steps} steps")


def add_export_command(subparsers: argparse._SubParsersAction) -> None:
    """`pst export FORMAT ...`."""
    p = subparsers.add_parser(
        "export",
        help="write a pst dataset in another format (lerobot)",
        description="Write a pst dataset in another format; `pst export FORMAT --help` for each.",
    )
    formats = p.add_subparsers(title="formats", metavar="FORMAT", required=True, help="the format to write")
    lerobot = formats.add_parser(
        "lerobot",
        help="a LeRobotDataset v3.0 folder, as LeRobot 0.4+ reads it (parquet, meta/info.json; state only)",
        description="Write the dataset as a LeRobotDataset v3.0 folder: data/chunk-000/file-000.parquet, "
        "meta/info.json, meta/tasks.parquet, meta/episodes/chunk-000/file-000.parquet, meta/stats.json. LeRobot "
        "loads it as it is; floats stay float64 and pst's layout travels in info.json, so `pst import lerobot` "
        "gives the dataset back exactly.",
    )
    lerobot.add_argument("dataset", type=Path, help="the pst dataset (.mcap)")
    lerobot.add_argument("dir", type=Path, metavar="DIR", help="the folder to create (must not exist, or be empty)")
    lerobot.set_defaults(run=_run_export_lerobot)


def _run_export_lerobot(args: argparse.Namespace) -> int:
    from pst.data.dataset import read_dataset
    from pst.data.lerobot import export_lerobot

    if not args.dataset.is_file():
        raise ValueError(f"dataset: {args.dataset} is not a file; give a .mcap dataset")
    data = read_dataset(args.dataset)
    export_lerobot(data, args.dir)
    _print_written(args.dir, len(data.episodes), sum(len(e) for e in data.episodes))
    return 0


def add_import_command(subparsers: argparse._SubParsersAction) -> None:
    """`pst import FORMAT ...`."""
    p = subparsers.add_parser(
        "import",
        help="convert another format into a pst dataset (lerobot, rosbag)",
        description="Convert another format into a pst dataset; `pst import FORMAT --help` for each.",
    )
    formats = p.add_subparsers(title="formats", metavar="FORMAT", required=True, help="the format to read")
    lerobot = formats.add_parser(
        "lerobot",
        help="a LeRobotDataset v3.0 or v2.0/v2.1 folder (state only)",
        description="Read a LeRobotDataset v3.0 (LeRobot 0.4+) or v2.0/v2.1 folder into a pst dataset, checking its "
        "metadata against its data and its parquet page checksums. A folder pst exported comes back "
        "exactly; another one needs its observation.state names in pst's form (ee.x, ee.y, ...; docs/DATASETS.md).",
    )
    lerobot.add_argument("dir", type=Path, metavar="DIR", help="the LeRobotDataset folder")
    lerobot.add_argument(
        "--out", type=Path, required=True, help="the pst dataset to write (.mcap); replaced atomically"
    )
    lerobot.add_argument(
        "--column",
        type=_column,
        action="append",
        default=[],
        metavar="FEATURE=NAME",
        help="the folder's NAME for a feature pst reads (observation.state, observation.environment_state, action, "
        "next.reward, next.success), e.g. --column observation.state=observation.ee_pose; repeat for each",
    )
    lerobot.set_defaults(run=_run_import_lerobot)
    rosbag = formats.add_parser(
        "rosbag",
        help="a ROS 2 bag (MCAP storage): poses, TF and joint states resampled onto the control rate",
        description="Read pose topics (geometry_msgs PoseStamped / TransformStamped, tf2_msgs TFMessage as "
        "TOPIC:CHILD_FRAME) and a gripper joint (sensor_msgs JointState as TOPIC:JOINT) from a ROS 2 bag, split "
        "it into episodes at gaps or at an episode topic's messages, and resample each onto the control rate "
        "(linear for positions and joints, SLERP for quaternions). docs/DATASETS.md, 'Your own data'.",
    )
    _rosbag_arguments(rosbag)
    rosbag.set_defaults(run=_run_import_rosbag)


def _run_import_rosbag(args: argparse.Namespace) -> int:
    from pst.data.rosbag import import_rosbag

    refuse_input_as_output(args.out, {"BAG": args.bag})
    _write(import_rosbag(args.bag, _rosbag_spec(args)), args.out)
    return 0


def _column(text: str) -> tuple[str, str]:
    feature, sep, name = text.partition("=")
    if not (sep and feature and name):
        raise argparse.ArgumentTypeError(f"expected FEATURE=NAME, got {text!r}")
    return feature, name


def _run_import_lerobot(args: argparse.Namespace) -> int:
    from pst.data.lerobot import import_lerobot

    refuse_input_as_output(args.out, {"DIR": args.dir})
    _write(import_lerobot(args.dir, columns=dict(args.column)), args.out)
    return 0


def _write(data: Dataset, out: Path) -> None:
    """Write an imported `Dataset` to `out` and say what it holds."""
    from pst.data.dataset import write_dataset

    m = data.metadata
    write_dataset(out, data.episodes, layout=m.layout, task=m.task, params=m.params, seed=m.seed, source=m.source)
    _print_written(out, len(data.episodes), sum(len(e) for e in data.episodes))


def _named(text: str) -> tuple[str, str]:
    name, sep, value = text.partition("=")
    if not sep or not name or not value:
        raise argparse.ArgumentTypeError(f"expected NAME=TOPIC, got {text!r}")
    return name, value


def _rosbag_arguments(p: argparse.ArgumentParser) -> None:
    """The options of `pst import rosbag`."""
    p.add_argument("bag", type=Path, metavar="BAG", help="a ROS 2 bag: its .mcap file or its rosbag2 folder")
    p.add_argument(
        "--ee", required=True, metavar="TOPIC", help="the EE pose: PoseStamped, TransformStamped or /tf:FRAME"
    )
    p.add_argument(
        "--entity",
        type=_named,
        action="append",
        default=[],
        metavar="NAME=TOPIC",
        help="a moving object's pose (repeat)",
    )
    p.add_argument(
        "--target",
        type=_named,
        action="append",
        default=[],
        metavar="NAME=TOPIC|x,y,z",
        help="a task point: a pose topic's position, or a fixed point (repeat)",
    )
    p.add_argument("--gripper", default=None, metavar="TOPIC[:JOINT]", help="the gripper's JointState (default: none)")
    p.add_argument(
        "--action-from",
        default="ee",
        metavar="ee|TOPIC",
        help="the action: the next step's EE pose (ee), or a topic of commanded poses (default: ee)",
    )
    p.add_argument("--rate", type=float, required=True, metavar="HZ", help="the control rate to resample onto")
    p.add_argument(
        "--gap",
        type=float,
        default=DEFAULT_GAP_PERIODS,
        metavar="N",
        help="a stream silent for more than N control periods ends an episode (default: %(default)s)",
    )
    p.add_argument("--episode-topic", default=None, metavar="TOPIC", help="each message on it starts an episode")
    p.add_argument("--task", default="rosbag", help="the dataset's task name (default: %(default)s)")
    p.add_argument("--out", type=Path, required=True, help="the pst dataset to write (.mcap); replaced atomically")


def _rosbag_spec(args: argparse.Namespace) -> RosbagImport:
    """The `RosbagImport` of `pst import rosbag`'s parsed arguments."""

    def target(name: str, value: str) -> tuple[str, Source | tuple[float, float, float]]:
        if value.startswith("/"):
            return name, Source.parse(value, f"--target {name}")
        try:
            point = tuple(float(v) for v in value.split(","))
        except ValueError:
            point = ()
        if len(point) != 3 or not np.isfinite(point).all():
            raise ValueError(f"--target {name}: expected a topic or a fixed point x,y,z, got {value!r}")
        x, y, z = point
        return name, (x, y, z)

    return RosbagImport(
        ee=Source.parse(args.ee, "--ee"),
        entities=tuple((n, Source.parse(t, f"--entity {n}")) for n, t in args.entity),
        targets=tuple(target(n, v) for n, v in args.target),
        gripper=None if args.gripper is None else Source.parse(args.gripper, "--gripper"),
        action_from=None if args.action_from == "ee" else Source.parse(args.action_from, "--action-from"),
        rate=args.rate,
        gap_periods=args.gap,
        episode_topic=args.episode_topic,
        task=args.task,
    )
