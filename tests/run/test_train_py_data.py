"""`train.py --data FILE.mcap` trains on any pst dataset: a teleoperated PushT dataset (its task is
simulated, so the run evaluates) and a ROS 2 bag's import (a recorded task: the layout decides the
problem spaces, and evaluation is skipped with its reason)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pygame
import pytest
from pst.data.dataset import Layout, read_dataset, write_dataset
from pst.data.rosbag import import_rosbag
from pst.deploy import PolicyRunner
from pst.tasks.recorded import RecordedTask, space_template
from pst.teleop import TeleopConfig, teleop
from pst.transforms.locality import choose_lam, episode_distances

from tests.data.test_rosbag import SPEC, write_bag
from tests.test_teleop import key, move, script

ROOT = Path(__file__).resolve().parents[2]
TINY = ["--device", "cpu", "--seeds", "1", "--epochs", "1", "--policy", "mlp"]


def _train_py():
    spec = importlib.util.spec_from_file_location("train_py", ROOT / "train.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_teleop_dataset_trains_and_evaluates(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    frames = []
    for _ in range(2):
        frames += [[move(150, 150)], [move(155, 150)], [move(160, 152)], [], [key(pygame.K_SPACE)], [key(pygame.K_k)]]
    teleop(tmp_path / "human.mcap", TeleopConfig(window=300, fps=0, seed=1), events=script(*frames))
    argv = ["--data", str(tmp_path / "human.mcap"), "--out", str(tmp_path / "run"), "--spaces", "P,T2"]
    argv += ["--eval-id", "2", "--eval-ood", "2", *TINY]
    assert _train_py().main(argv) == 0, capsys.readouterr().err
    results = json.loads((tmp_path / "run/results.json").read_text())
    assert results["config"]["env"] == "rust-pusht" and results["config"]["demos"] == 2
    assert results["config"]["data"] == str(tmp_path / "human.mcap") and results["dataset"] == results["config"]["data"]
    assert [r["label"] for r in results["summary"]] == ["P", "T2"] and len(results["episodes"]) == 2 * 4
    assert (tmp_path / "run/report.md").exists()


def test_a_rosbag_import_trains_and_skips_evaluation(tmp_path, capsys):
    write_bag(tmp_path / "arm.mcap", spans=((0.0, 1.5), (3.0, 4.5)))
    data = import_rosbag(tmp_path / "arm.mcap", SPEC)
    m = data.metadata
    write_dataset(
        tmp_path / "arm-demos.mcap",
        data.episodes,
        layout=m.layout,
        task=m.task,
        params=m.params,
        seed=None,
        source=m.source,
    )
    argv = ["--data", str(tmp_path / "arm-demos.mcap"), "--out", str(tmp_path / "run"), *TINY]
    assert _train_py().main(argv) == 0, capsys.readouterr().err
    out = capsys.readouterr().out
    assert "evaluation skipped: the dataset's task 'rosbag' is not a simulated task pst knows" in out
    results = json.loads((tmp_path / "run/results.json").read_text())
    assert "episodes" not in results and results["config"]["env"] == "rosbag"
    assert [(t["tag"], t["seed"]) for t in results["trainings"]] == [("P", 0), ("T1", 0), ("T2", 0)]
    # T2's λ from the demonstrations, as `pst lambda` chooses it.
    assert results["lam"] == choose_lam(episode_distances(data.episodes, ("cube",), ("bin",))).lam
    # The checkpoint acts: the layout (a cube, a fixed bin, a gripper) travels inside it.
    runner = PolicyRunner(tmp_path / "run" / results["trainings"][2]["checkpoint"], device="cpu")
    episode = read_dataset(tmp_path / "arm-demos.mcap").episodes[0]
    assert runner.info()["entities"] == ["cube"] and runner.info()["extras"] == ["gripper"]
    action = runner.act(episode.obs[0])
    assert action.shape == (8,) and np.isfinite(action).all()


@pytest.mark.parametrize(
    "pose, actions, frame, extras",
    [
        ("SE3", ("x", "y", "z", "qw", "qx", "qy", "qz", "gripper"), "full", ("gripper",)),
        ("SE3", ("x", "y", "z", "yaw"), "yaw", ()),
        ("SE3", ("x", "y", "z", "gripper"), "translation", ("gripper",)),
        ("SE2", ("x", "y"), "translation", ()),
        ("SE2", ("x", "y", "theta"), "full", ()),
    ],
)
def test_space_template_follows_the_action_names(pose, actions, frame, extras):
    layout = Layout(pose=pose, entities=("cube",), targets=(), extras=(), actions=actions, init=(), dt=0.1)
    template = space_template(layout)
    assert (template.dim, template.frame, template.action, template.action_extra_names) == (
        2 if pose == "SE2" else 3,
        frame,
        "absolute",
        extras,
    )


def test_space_template_refuses_actions_without_an_ee_command():
    layout = Layout(pose="SE3", entities=(), targets=(), extras=(), actions=("joint0",), init=(), dt=0.1)
    with pytest.raises(ValueError, match=r"action names \['joint0'\] start with no SE3 EE command"):
        space_template(layout)
    with pytest.raises(ValueError, match="holds no episodes"):
        RecordedTask("arm", layout, [])


def test_train_py_refuses_env_with_data(tmp_path, capsys):
    path = tmp_path / "d.mcap"
    path.write_bytes(b"")
    with pytest.raises(SystemExit):
        _train_py().main(["--data", str(path), "--env", "rust-pusht"])
    assert "--env: a --data run takes its task from the dataset" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        _train_py().main(["--data", str(tmp_path / "none.mcap")])
    assert "--data: " in capsys.readouterr().err
