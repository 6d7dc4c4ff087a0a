"""The `pst import` and `pst export` commands: other formats into pst datasets and out of them.

    pst export lerobot DATASET.mcap DIR          a LeRobotDataset v3.0 folder (pst.data.lerobot)
    pst import lerobot DIR --out DATASET.mcap [--column FEATURE=NAME ...]
    pst import rosbag BAG --ee TOPIC [--entity NAME=TOPIC] ... --rate HZ --out DATASET.mcap   (pst.data.rosbag)

Each format's module does the work; this one declares the command lines. pyarrow and the
ROS 2 decoders are imported only when their command runs.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pst.data.rosbag import add_arguments as rosbag_arguments
from pst.fileio import refuse_input_as_output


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
    rosbag_arguments(rosbag)
    rosbag.set_defaults(run=_run_import_rosbag)


def _run_import_rosbag(args: argparse.Namespace) -> int:
    from pst.data.rosbag import import_rosbag, spec_of_args

    refuse_input_as_output(args.out, {"BAG": args.bag})
    _write(import_rosbag(args.bag, spec_of_args(args)), args.out)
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


def _write(data, out: Path) -> None:
    """Write an imported `Dataset` to `out` and say what it holds."""
    from pst.data.dataset import write_dataset

    m = data.metadata
    write_dataset(out, data.episodes, layout=m.layout, task=m.task, params=m.params, seed=m.seed, source=m.source)
    _print_written(out, len(data.episodes), sum(len(e) for e in data.episodes))
