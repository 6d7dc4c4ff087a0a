"""`pst import rosbag`: ROS 2 bags written with mcap-ros2-support's own writer (CDR encoded from
the message definitions, as rosbag2 records them) come back as episodes on the control grid:
poses interpolated (SLERP for quaternions), TF frames and joints selected, episodes split at
gaps and at an episode topic, actions the next step's EE pose."""

from __future__ import annotations

import re

import numpy as np
import pytest
from mcap_ros2.writer import Writer
from pst.cli import main
from pst.data.dataset import read_dataset
from pst.data.rosbag import RosbagImport, Source, import_rosbag

SEP = "=" * 80 + "\n"
TIME = "int32 sec\nuint32 nanosec\n"
HEADER = "builtin_interfaces/Time stamp\nstring frame_id\n"
QUAT = "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n"
XYZ = "float64 x\nfloat64 y\nfloat64 z\n"
POSE_STAMPED = (
    "std_msgs/Header header\ngeometry_msgs/Pose pose\n"
    + f"{SEP}MSG: std_msgs/Header\n{HEADER}{SEP}MSG: builtin_interfaces/Time\n{TIME}"
    + f"{SEP}MSG: geometry_msgs/Pose\ngeometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n"
    + f"{SEP}MSG: geometry_msgs/Point\n{XYZ}{SEP}MSG: geometry_msgs/Quaternion\n{QUAT}"
)
TF_MESSAGE = (
    "geometry_msgs/TransformStamped[] transforms\n"
    + f"{SEP}MSG: geometry_msgs/TransformStamped\nstd_msgs/Header header\nstring child_frame_id\n"
    + "geometry_msgs/Transform transform\n"
    + f"{SEP}MSG: std_msgs/Header\n{HEADER}{SEP}MSG: builtin_interfaces/Time\n{TIME}"
    + f"{SEP}MSG: geometry_msgs/Transform\ngeometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n"
    + f"{SEP}MSG: geometry_msgs/Vector3\n{XYZ}{SEP}MSG: geometry_msgs/Quaternion\n{QUAT}"
)
JOINT_STATE = (
    "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n"
    + f"{SEP}MSG: std_msgs/Header\n{HEADER}{SEP}MSG: builtin_interfaces/Time\n{TIME}"
)
STRING = "string data\n"

T0_NS = 1_700_000_000 * 10**9
"""Bag times are ROS time, nanoseconds since the epoch; the trajectories below are functions of
the seconds after it."""


def _ns(s: float) -> int:
    return T0_NS + round(s * 1e9)


def _stamp(s: float) -> dict:
    sec, nanosec = divmod(_ns(s), 10**9)
    return {"sec": sec, "nanosec": nanosec}


def _yaw_quat(yaw: float) -> dict:
    return {"x": 0.0, "y": 0.0, "z": np.sin(yaw / 2), "w": np.cos(yaw / 2)}


def ee_pose(s: float) -> np.ndarray:
    """The EE moves at 0.1 m/s along x and turns at 0.5 rad/s about z: pst x, y, z, qw, qx, qy, qz."""
    return np.array([0.3 + 0.1 * s, -0.2, 0.5, np.cos(0.25 * s), 0.0, 0.0, np.sin(0.25 * s)])


def write_bag(path, spans=((0.0, 2.0),), ee_hz=50.0, cube_hz=30.0, episode_starts=()) -> None:
    """EE poses (PoseStamped), a cube and the tool in /tf, a gripper JointState, over `spans` (s)."""
    with open(path, "wb") as stream:
        writer = Writer(stream)
        pose = writer.register_msgdef("geometry_msgs/msg/PoseStamped", POSE_STAMPED)
        tf = writer.register_msgdef("tf2_msgs/msg/TFMessage", TF_MESSAGE)
        joints = writer.register_msgdef("sensor_msgs/msg/JointState", JOINT_STATE)
        string = writer.register_msgdef("std_msgs/msg/String", STRING)
        messages = []
        for a, b in spans:
            for t in np.arange(a, b + 1e-9, 1 / ee_hz):
                p = ee_pose(t)
                msg = {
                    "header": {"stamp": _stamp(t), "frame_id": "world"},
                    "pose": {
                        "position": {"x": p[0], "y": p[1], "z": p[2]},
                        "orientation": {"x": p[4], "y": p[5], "z": p[6], "w": p[3]},
                    },
                }
                messages.append((t, "/ee_pose", pose, msg))
                gripper = {
                    "header": {"stamp": _stamp(t), "frame_id": ""},
                    "name": ["wrist", "finger"],
                    "position": [9.0, 0.04 * t],
                    "velocity": [],
                    "effort": [],
                }
                messages.append((t, "/joint_states", joints, gripper))
            for t in np.arange(a, b + 1e-9, 1 / cube_hz):
                transforms = [
                    {
                        "header": {"stamp": _stamp(t), "frame_id": "world"},
                        "child_frame_id": child,
                        "transform": {
                            "translation": {"x": x, "y": 0.1 * t, "z": 0.0},
                            "rotation": _yaw_quat(yaw),
                        },
                    }
                    for child, x, yaw in (("table", 5.0, 0.0), ("cube", 0.6, 3.0 * t))
                ]
                messages.append((t, "/tf", tf, {"transforms": transforms}))
        for t in episode_starts:
            messages.append((t, "/episode", string, {"data": "start"}))
        for i, (t, topic, schema, msg) in enumerate(sorted(messages, key=lambda m: m[0])):
            ns = _ns(t)
            writer.write_message(topic, schema, msg, log_time=ns, publish_time=ns, sequence=i)
        writer.finish()


SPEC = RosbagImport(
    ee=Source("/ee_pose"),
    entities=(("cube", Source("/tf", "cube")),),
    targets=(("bin", (0.8, 0.1, 0.0)),),
    gripper=Source("/joint_states", "finger"),
    rate=10.0,
)


def _yaw(q: np.ndarray) -> np.ndarray:
    return 2 * np.arctan2(q[..., 3], q[..., 0])


def test_poses_are_resampled_onto_the_control_grid(tmp_path):
    write_bag(tmp_path / "demo.mcap")
    data = import_rosbag(tmp_path / "demo.mcap", SPEC)
    layout = data.metadata.layout
    assert (layout.pose, layout.entities, layout.targets, layout.extras, layout.dt) == (
        "SE3",
        ("cube",),
        ("bin",),
        ("gripper",),
        0.1,
    )
    assert layout.actions == ("x", "y", "z", "qw", "qx", "qy", "qz", "gripper")
    (episode,) = data.episodes
    # Both streams start at 0 and end at 2 s: 21 grid points, the last only the 20th step's action.
    assert len(episode) == 20 and data.metadata.source == "rosbag"
    grid = 0.1 * np.arange(21)
    expected = np.stack([ee_pose(t) for t in grid])
    np.testing.assert_allclose(episode.obs.ee, expected[:20], atol=1e-9)
    np.testing.assert_allclose(episode.actions[:, :7], expected[1:], atol=1e-9)
    np.testing.assert_allclose(episode.obs.extras[:, 0], 0.04 * grid[:20], atol=1e-9)
    np.testing.assert_allclose(episode.actions[:, 7], 0.04 * grid[1:], atol=1e-9)
    # The cube, sampled at 30 Hz, is interpolated between samples 33 ms apart: its yaw (3 rad/s)
    # by SLERP lies on the true rotation, exactly up to rounding.
    cube = episode.obs.entities[:, 0]
    np.testing.assert_allclose(cube[:, :3], np.stack([[0.6, 0.1 * t, 0.0] for t in grid[:20]]), atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(cube[:, 3:], axis=1), 1.0, atol=1e-12)
    assert (cube[:, 3] >= 0).all()
    angle = np.angle(np.exp(1j * (_yaw(cube[:, 3:]) - 3.0 * grid[:20])))
    np.testing.assert_allclose(angle, 0.0, atol=1e-9)
    np.testing.assert_array_equal(episode.obs.targets, np.tile([[[0.8, 0.1, 0.0]]], (20, 1, 1)))
    np.testing.assert_allclose(episode.init, cube[0])


def test_episodes_split_at_gaps_and_at_an_episode_topic(tmp_path):
    write_bag(tmp_path / "two.mcap", spans=((0.0, 1.0), (3.0, 4.5)))
    lengths = [len(e) for e in import_rosbag(tmp_path / "two.mcap", SPEC).episodes]
    assert lengths == [10, 15]
    # A gap shorter than --gap periods is bridged by interpolation instead.
    bridged = import_rosbag(tmp_path / "two.mcap", RosbagImport(**{**SPEC.__dict__, "gap_periods": 25.0}))
    assert [len(e) for e in bridged.episodes] == [45]
    write_bag(tmp_path / "marked.mcap", spans=((0.0, 3.0),), episode_starts=(0.0, 1.2))
    marked = import_rosbag(tmp_path / "marked.mcap", RosbagImport(**{**SPEC.__dict__, "episode_topic": "/episode"}))
    starts = [1e-9 * (e.meta["start_ns"] - T0_NS) for e in marked.episodes]
    np.testing.assert_allclose(starts, [0.0, 1.2], atol=1e-6)
    # 0 to 1.2 s: 13 grid points, 12 steps; 1.2 to 3 s: 19 points, 18 steps.
    assert [len(e) for e in marked.episodes] == [12, 18]


def test_cli_imports_a_rosbag2_folder(tmp_path, capsys):
    (tmp_path / "bag").mkdir()
    write_bag(tmp_path / "bag/bag_0.mcap")
    argv = ["import", "rosbag", str(tmp_path / "bag"), "--ee", "/tf:cube", "--entity", "table=/tf:table"]
    argv += [
        "--target",
        "bin=0.8,0.1,0",
        "--gripper",
        "/joint_states:finger",
        "--rate",
        "5",
        "--out",
        str(tmp_path / "d.mcap"),
    ]
    assert main(argv) == 0, capsys.readouterr().err
    assert "1 episodes, 10 steps" in capsys.readouterr().out
    data = read_dataset(tmp_path / "d.mcap")
    assert data.metadata.task == "rosbag" and data.metadata.params["ee"] == "/tf:cube"
    np.testing.assert_allclose(
        data.episodes[0].obs.entities[:, 0, :3], [[5.0, 0.1 * k / 5, 0.0] for k in range(10)], atol=1e-9
    )


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--ee", "/nowhere"], "has no messages on /nowhere"),
        (["--ee", "/tf"], "a TFMessage topic needs a child frame"),
        (["--ee", "/tf:gripper_link"], "no sample of frame or joint 'gripper_link' on /tf"),
        (["--ee", "/joint_states"], "a JointState topic cannot give a pose"),
        (["--ee", "/ee_pose", "--gripper", "/ee_pose"], "--gripper: /ee_pose is not a sensor_msgs/msg/JointState"),
        (["--ee", "/ee_pose", "--target", "bin=1,2"], "--target bin: expected a topic or a fixed point x,y,z"),
        (["--ee", "/ee_pose", "--rate", "0"], "--rate: expected a positive number of Hz"),
        (["--ee", "/ee_pose", "--episode-topic", "/none"], "--episode-topic: .* has no messages on /none"),
        (["--ee", "ee_pose"], "--ee: expected a topic"),
    ],
)
def test_cli_refuses_what_the_bag_cannot_give(tmp_path, capsys, argv, message):
    write_bag(tmp_path / "b.mcap", spans=((0.0, 0.5),))
    rate = [] if "--rate" in argv else ["--rate", "10"]
    assert main(["import", "rosbag", str(tmp_path / "b.mcap"), *argv, *rate, "--out", str(tmp_path / "d.mcap")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("pst: error: ") and len(err.strip().splitlines()) == 1
    assert re.search(message, err), err
    assert not (tmp_path / "d.mcap").exists()
