"""`pst import ... --out` never writes over its input: `--out bag.mcap` replaced the user's only
recording with the import, and `pst import lerobot D --out D/meta/info.json` wiped that file.
An `--out` that is the input by any name (a symlink, a hard link, `x/../bag.mcap`) or lies inside
an input folder is refused with exit status 2, and the input is left byte for byte."""

from __future__ import annotations

import os

import numpy as np
import pytest
from pst.cli import main
from pst.data.dataset import Layout, write_dataset
from pst.data.episode import Episode
from pst.data.lerobot import export_lerobot
from pst.transforms.observation import Observation

from tests.data.test_rosbag import write_bag


def _aliases(tmp_path, target):
    """Other names of `target`: itself, a detour through its folder, a symlink, a hard link."""
    (tmp_path / "sub").mkdir()
    os.symlink(target, tmp_path / "link")
    os.link(target, tmp_path / "hard")
    return {
        "itself": target,
        "detour": tmp_path / "sub" / ".." / target.name,
        "symlink": tmp_path / "link",
        "hard link": tmp_path / "hard",
    }


@pytest.mark.parametrize("alias", ["itself", "detour", "symlink", "hard link"])
def test_rosbag_import_refuses_to_write_over_the_bag(tmp_path, capsys, alias):
    bag = tmp_path / "bag.mcap"
    write_bag(bag, spans=((0.0, 0.5),))
    before = bag.read_bytes()
    out = _aliases(tmp_path, bag)[alias]
    assert main(["import", "rosbag", str(bag), "--ee", "/ee_pose", "--rate", "10", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"pst: error: --out: {out} ") and "the input BAG" in err, err
    assert bag.read_bytes() == before


def test_rosbag_import_refuses_to_write_inside_a_rosbag2_folder_it_reads(tmp_path, capsys):
    (tmp_path / "bag").mkdir()
    write_bag(tmp_path / "bag/bag_0.mcap", spans=((0.0, 0.5),))
    out = tmp_path / "bag/bag_1.mcap"
    assert main(["import", "rosbag", str(tmp_path / "bag"), "--ee", "/ee_pose", "--rate", "10", "--out", str(out)]) == 2
    assert "lies inside the input BAG" in capsys.readouterr().err
    assert not out.exists()


def _dataset(path) -> None:
    layout = Layout(pose="SE2", entities=(), targets=(), extras=(), actions=("x", "y", "theta"), init=(), dt=0.1)
    obs = Observation(np.zeros((3, 3)), np.zeros((3, 0, 3)), np.zeros((3, 0, 2)), np.zeros((3, 0)))
    episode = Episode(obs, np.zeros((3, 3)), np.zeros(3), np.zeros(0), False, {})
    write_dataset(path, [episode], layout=layout, task="t", params={}, seed=None, source="test")


def test_lerobot_import_refuses_to_write_inside_the_folder_it_reads(tmp_path, capsys):
    _dataset(tmp_path / "d.mcap")
    export_lerobot(tmp_path / "d.mcap", tmp_path / "D")
    info = tmp_path / "D/meta/info.json"
    before = info.read_bytes()
    assert main(["import", "lerobot", str(tmp_path / "D"), "--out", str(info)]) == 2
    assert "--out: " in capsys.readouterr().err
    assert info.read_bytes() == before


def test_export_refuses_the_dataset_itself_as_its_folder(tmp_path, capsys):
    # Held by the rule that DIR must be new or empty, so a folder can never hold the dataset.
    dataset = tmp_path / "d.mcap"
    _dataset(dataset)
    before = dataset.read_bytes()
    assert main(["export", "lerobot", str(dataset), str(dataset)]) == 2
    assert "DIR: " in capsys.readouterr().err
    assert dataset.read_bytes() == before
