"""pst's LeRobotDataset v3.0 import and export against the real LeRobot 0.6.1: a dataset LeRobot's
own API writes imports into pst and trains with `train.py --data`; a pst export loads in
LeRobot with no conversion, holds pst's numbers bit for bit, and comes back bit-exactly after
LeRobot rewrites it through its own API. Runs in the venv of `make lerobot-env`."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

# A submodule: `import lerobot` alone finds this folder (tests/ is on sys.path) as a namespace package.
pytest.importorskip(
    "lerobot.datasets.lerobot_dataset", reason="needs lerobot (Python >= 3.12): make lerobot-env && make test-lerobot"
)

import pyarrow as pa  # noqa: E402
from lerobot.datasets.lerobot_dataset import LeRobotDataset  # noqa: E402
from pst.data.dataset import Layout, read_dataset, write_dataset  # noqa: E402
from pst.data.episode import Episode  # noqa: E402
from pst.data.lerobot import export_lerobot, import_lerobot  # noqa: E402
from pst.transforms.observation import Observation  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
PUSHT = Layout(
    pose="SE2", entities=("block",), targets=("goal",), extras=(), actions=("x", "y"), init=("x", "y", "theta"), dt=0.1
)
LEROBOT_FEATURES = {
    "observation.state": {"dtype": "float32", "shape": (3,), "names": ["ee.x", "ee.y", "ee.theta"]},
    "observation.environment_state": {
        "dtype": "float32",
        "shape": (5,),
        "names": ["block.x", "block.y", "block.theta", "goal.x", "goal.y"],
    },
    "action": {"dtype": "float32", "shape": (2,), "names": ["x", "y"]},
    "next.reward": {"dtype": "float32", "shape": (1,), "names": None},
    "next.success": {"dtype": "bool", "shape": (1,), "names": None},
}


def _pst_episodes(lengths=(6, 1, 9), seed=0) -> list[Episode]:
    rng = np.random.default_rng(seed)
    out = []
    for i, T in enumerate(lengths):
        obs = Observation(
            rng.uniform(0, 512, (T, 3)),
            rng.uniform(0, 512, (T, 1, 3)),
            rng.uniform(0, 512, (T, 1, 2)),
            np.zeros((T, 0)),
        )
        actions = rng.uniform(0, 512, (T, 2))
        actions[0, 0] = 0.1 + 0.2  # a float64 that float32 or a decimal round trip would change
        out.append(Episode(obs, actions, rng.normal(size=T), rng.normal(size=3), i % 2 == 0, {"index": i}))
    return out


def _write_pst(path: Path) -> None:
    write_dataset(
        path, _pst_episodes(), layout=PUSHT, task="push-t", params={"w": 512}, seed=3, source="scripted expert"
    )


def _lerobot_writes(root: Path, lengths=(12, 9, 15, 10)) -> list[dict[str, np.ndarray]]:
    """A dataset written with LeRobot's own API (create, add_frame, save_episode, finalize);
    returns each episode's columns as written."""
    ds = LeRobotDataset.create("local/pusht", fps=10, features=LEROBOT_FEATURES, root=root, use_videos=False)
    rng = np.random.default_rng(1)
    written = []
    for T in lengths:
        columns = {
            "observation.state": rng.uniform(0, 512, (T, 3)).astype(np.float32),
            "observation.environment_state": rng.uniform(0, 512, (T, 5)).astype(np.float32),
            "action": rng.uniform(0, 512, (T, 2)).astype(np.float32),
            "next.reward": rng.normal(size=(T, 1)).astype(np.float32),
            "next.success": (np.arange(T) == T - 1)[:, None] & (T % 2 == 0),
        }
        for t in range(T):
            ds.add_frame({**{k: v[t] for k, v in columns.items()}, "task": "push the T"})
        ds.save_episode()
        written.append(columns)
    ds.finalize()
    return written


def test_a_dataset_lerobots_api_writes_imports_and_trains(tmp_path):
    written = _lerobot_writes(tmp_path / "lerobot")
    data = import_lerobot(tmp_path / "lerobot")
    assert (data.metadata.task, data.metadata.source, data.metadata.layout.dt) == ("push the T", "lerobot", 0.1)
    assert [len(e) for e in data.episodes] == [12, 9, 15, 10]
    for episode, columns in zip(data.episodes, written):
        np.testing.assert_array_equal(episode.obs.ee, columns["observation.state"])
        np.testing.assert_array_equal(episode.obs.entities[:, 0], columns["observation.environment_state"][:, :3])
        np.testing.assert_array_equal(episode.obs.targets[:, 0], columns["observation.environment_state"][:, 3:])
        np.testing.assert_array_equal(episode.actions, columns["action"])
        np.testing.assert_array_equal(episode.rewards, columns["next.reward"][:, 0])
        assert episode.success == bool(columns["next.success"][-1, 0])
    out = tmp_path / "pusht.mcap"
    cli = [sys.executable, "-m", "pst", "import", "lerobot", str(tmp_path / "lerobot"), "--out", str(out)]
    done = subprocess.run(cli, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "4 episodes, 46 steps" in done.stdout
    train = [sys.executable, str(REPO / "train.py"), "--data", str(out), "--spaces", "T2", "--epochs", "2"]
    train += ["--seeds", "1", "--device", "cpu", "--out", str(tmp_path / "run")]
    done = subprocess.run(train, capture_output=True, text=True, timeout=600, env={**os.environ, "PYTHONWARNINGS": ""})
    assert done.returncode == 0, done.stderr[-3000:]
    results = json.loads((tmp_path / "run/results.json").read_text())
    (training,) = results["trainings"]
    assert (training["tag"], training["seed"]) == ("T2", 0) and np.isfinite(training["final_loss"])
    assert (tmp_path / "run" / training["checkpoint"]).is_file()
    assert results["evaluation"].startswith("evaluation skipped")  # "push the T" is no task pst simulates


def test_a_pst_export_loads_in_lerobot_without_conversion(tmp_path):
    _write_pst(tmp_path / "pusht.mcap")
    data = read_dataset(tmp_path / "pusht.mcap")
    export_lerobot(data, tmp_path / "lr")
    ds = LeRobotDataset("local/pst", root=tmp_path / "lr")
    assert (ds.meta.total_episodes, ds.num_frames, ds.fps) == (3, 16, 10)
    rows = _columns(ds)
    state, env = rows["observation.state"], rows["observation.environment_state"]
    want_state = np.concatenate([e.obs.ee for e in data.episodes])
    want_env = np.concatenate([np.concatenate([e.obs.entities[:, 0], e.obs.targets[:, 0]], 1) for e in data.episodes])
    assert state.dtype == np.float64 and state.tobytes() == want_state.tobytes()
    assert env.tobytes() == want_env.tobytes()
    assert rows["action"].tobytes() == np.concatenate([e.actions for e in data.episodes]).tobytes()
    item = ds[7]  # the first step of the third episode, through LeRobot's own indexing
    assert int(item["episode_index"]) == 2 and int(item["frame_index"]) == 0
    np.testing.assert_array_equal(item["action"].numpy(), data.episodes[2].actions[0].astype(np.float32))
    assert item["task"] == "push-t"
    assert set(ds.meta.stats["action"]) >= {"min", "max", "mean", "std", "count", "q01", "q99"}


def test_a_pst_export_comes_back_bit_exactly_after_lerobot_rewrites_it(tmp_path):
    """LeRobot reads the export and writes every frame again through its own API; pst's numbers,
    layout and dataset metadata (which ride in the state feature's entry) survive, and so does
    each episode's success (next.success); the per-episode init and meta do not (LeRobot's
    writer keeps no extra episode columns)."""
    _write_pst(tmp_path / "pusht.mcap")
    data = read_dataset(tmp_path / "pusht.mcap")
    export_lerobot(data, tmp_path / "lr")
    assert _same(import_lerobot(tmp_path / "lr"), data, per_episode_extras=True)
    source = LeRobotDataset("local/pst", root=tmp_path / "lr")
    copy = LeRobotDataset.create(
        "local/copy", fps=source.fps, features=source.meta.features, root=tmp_path / "copy", use_videos=False
    )
    rows = _columns(source)
    tasks = {i: t for t, i in source.meta.tasks["task_index"].items()}
    skip = {"timestamp", "frame_index", "episode_index", "index", "task_index"}
    for e in range(source.meta.total_episodes):
        ep = source.meta.episodes[e]
        for i in range(ep["dataset_from_index"], ep["dataset_to_index"]):
            frame = {k: np.atleast_1d(v[i]) for k, v in rows.items() if k not in skip}
            copy.add_frame({**frame, "task": tasks[int(rows["task_index"][i])]})
        copy.save_episode()
    copy.finalize()
    back = import_lerobot(tmp_path / "copy")
    assert _same(back, data, per_episode_extras=False)
    assert [e.init.shape for e in back.episodes] == [(0,)] * 3


def _columns(ds: LeRobotDataset) -> dict[str, np.ndarray]:
    """Every column of a LeRobot dataset as LeRobot holds it (arrow: HF's numpy view would cast
    float64 to float32), `(N, D)` or `(N,)`."""
    table = ds.hf_dataset.with_format("arrow")[:]
    out = {}
    for name in table.column_names:
        values = table.column(name).combine_chunks()
        if pa.types.is_fixed_size_list(values.type):
            out[name] = values.flatten().to_numpy().reshape(len(table), values.type.list_size)
        else:
            out[name] = values.to_numpy(zero_copy_only=False)
    return out


def _same(a, b, per_episode_extras: bool) -> bool:
    assert a.metadata.layout == b.metadata.layout
    for key in ("task", "params", "seed", "source"):
        assert getattr(a.metadata, key) == getattr(b.metadata, key), key
    assert [len(e) for e in a.episodes] == [len(e) for e in b.episodes]
    for x, y in zip(a.episodes, b.episodes):
        for field in ("ee", "entities", "targets", "extras"):
            assert getattr(x.obs, field).tobytes() == getattr(y.obs, field).tobytes(), field
        assert x.actions.tobytes() == y.actions.tobytes() and x.rewards.tobytes() == y.rewards.tobytes()
        assert x.success == y.success
        if per_episode_extras:
            assert x.init.tobytes() == y.init.tobytes() and x.meta == y.meta
    return True
