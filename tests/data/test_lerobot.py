"""LeRobotDataset export (v3.0) and import (v3.0, v2.x) (`pst.data.lerobot`, `pst export/import
lerobot`): the folder has LeRobot's layout and columns, a round trip gives back every episode and
step bit for bit, metadata included, and a LeRobot dataset that pst did not write imports by its
names. tests/lerobot/ checks the same against the real LeRobot; tests/data/test_lerobot_refusals.py
what a damaged or inconsistent folder gets."""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from pst.cli import main
from pst.data.dataset import Layout, read_dataset, write_dataset
from pst.data.episode import Episode
from pst.data.lerobot import LeRobotFormatError, export_lerobot, import_lerobot
from pst.data.lerobot._common import state_names as state_names_of
from pst.transforms.observation import Observation

SE3 = Layout(
    pose="SE3",
    entities=("cube", "peg"),
    targets=("goal",),
    extras=("gripper",),
    actions=("x", "y", "z", "gripper"),
    init=("x", "y", "z"),
    dt=0.0125,
)


def _episodes(layout: Layout, lengths=(5, 1, 7), seed=0) -> list[Episode]:
    rng = np.random.default_rng(seed)
    P, Q = layout.pose_dim, layout.point_dim
    K, F, E = len(layout.entities), len(layout.targets), len(layout.extras)
    out = []
    for i, T in enumerate(lengths):

        def poses(*lead):
            p = rng.normal(size=(*lead, P))
            if P == 7:
                p[..., 3:] /= np.linalg.norm(p[..., 3:], axis=-1, keepdims=True)
            return p

        obs = Observation(poses(T), poses(T, K), rng.normal(size=(T, F, Q)), rng.normal(size=(T, E)))
        actions = rng.normal(size=(T, len(layout.actions)))
        # Values a float32 or a decimal round trip would change.
        actions[0, 0], obs.ee[0, 0] = 0.1 + 0.2, -0.0
        out.append(
            Episode(obs, actions, rng.normal(size=T), rng.normal(size=len(layout.init)), i % 2 == 0, {"index": i})
        )
    return out


def _write(path, layout: Layout, episodes) -> None:
    write_dataset(
        path, episodes, layout=layout, task="real-arm", params={"table_height": 0.8}, seed=None, source="teleop"
    )


def _assert_same(a, b) -> None:
    assert a.metadata.layout == b.metadata.layout
    for key in ("task", "params", "seed", "source"):
        assert getattr(a.metadata, key) == getattr(b.metadata, key)
    assert len(a.episodes) == len(b.episodes)
    for x, y in zip(a.episodes, b.episodes):
        for field in ("ee", "entities", "targets", "extras"):
            got, want = getattr(x.obs, field), getattr(y.obs, field)
            assert got.shape == want.shape and got.tobytes() == want.tobytes(), field
        for field in ("actions", "rewards", "init"):
            got, want = getattr(x, field), getattr(y, field)
            assert got.shape == want.shape and got.tobytes() == want.tobytes(), field
        assert (x.success, x.meta) == (y.success, y.meta)


def test_round_trip_is_exact(tmp_path):
    source = tmp_path / "arm.mcap"
    _write(source, SE3, _episodes(SE3))
    data = read_dataset(source)
    export_lerobot(source, tmp_path / "lerobot")
    _assert_same(import_lerobot(tmp_path / "lerobot"), data)


def test_export_has_lerobots_v30_layout(tmp_path):
    source = tmp_path / "arm.mcap"
    episodes = _episodes(SE3, lengths=(4, 3))
    _write(source, SE3, episodes)
    out = export_lerobot(source, tmp_path / "lerobot")
    assert sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file()) == [
        "data/chunk-000/file-000.parquet",
        "meta/episodes/chunk-000/file-000.parquet",
        "meta/info.json",
        "meta/stats.json",
        "meta/tasks.parquet",
    ]
    info = json.loads((out / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 80
    assert (info["total_episodes"], info["total_frames"], info["total_tasks"]) == (2, 7, 1)
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    features = info["features"]
    assert features["observation.state"]["names"] == [
        "ee.x",
        "ee.y",
        "ee.z",
        "ee.qw",
        "ee.qx",
        "ee.qy",
        "ee.qz",
        "gripper",
    ]
    assert features["observation.state"]["pst"]["source"] == "teleop"
    assert features["observation.environment_state"]["shape"] == [2 * 7 + 3]
    assert features["observation.environment_state"]["names"][7:10] == ["peg.x", "peg.y", "peg.z"]
    assert features["observation.environment_state"]["names"][-3:] == ["goal.x", "goal.y", "goal.z"]
    meta = pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert [(m["episode_index"], m["length"], m["dataset_from_index"], m["dataset_to_index"]) for m in meta] == [
        (0, 4, 0, 4),
        (1, 3, 4, 7),
    ]
    assert meta[1]["stats/action/max"] == episodes[1].actions.max(axis=0).tolist()
    assert meta[1]["pst/success"] is False and json.loads(meta[1]["pst/meta"]) == {"index": 1}
    tasks = pq.read_table(out / "meta/tasks.parquet")
    assert tasks.to_pylist() == [{"task_index": 0, "task": "real-arm"}]
    assert json.loads(tasks.schema.metadata[b"pandas"])["index_columns"] == ["task"]
    stats = json.loads((out / "meta/stats.json").read_text())
    assert stats["action"]["count"] == [7] and set(stats["action"]) >= {"q01", "q50", "q99"}
    path = out / "data/chunk-000/file-000.parquet"
    assert pq.ParquetFile(path).metadata.num_row_groups == 2  # one per episode, as LeRobot writes them
    table = pq.read_table(path)
    assert table.column("index").to_pylist() == list(range(7))
    assert table.column("frame_index").to_pylist() == [0, 1, 2, 3, 0, 1, 2]
    assert table.column("next.done").to_pylist() == [False, False, False, True, False, False, True]
    assert table.column("next.success").to_pylist() == [False, False, False, True, False, False, False]
    assert table.schema.field("action").type == pa.list_(pa.float64(), 4)
    np.testing.assert_allclose(table.column("timestamp").to_numpy()[4:], [0.0, 0.0125, 0.025])


def _write_v21(folder, data) -> None:
    """A folder as pst's v2.1 export wrote it (one parquet file per episode, pst's record in
    info.json, init/success/meta on the episode lines)."""
    m, layout = data.metadata, data.metadata.layout
    state_names, env_names = state_names_of(layout)
    features = {
        "observation.state": {"dtype": "float64", "shape": [len(state_names)], "names": state_names},
        "observation.environment_state": {"dtype": "float64", "shape": [len(env_names)], "names": env_names},
        "action": {"dtype": "float64", "shape": [len(layout.actions)], "names": list(layout.actions)},
        "next.reward": {"dtype": "float64", "shape": [1], "names": None},
        "frame_index": {"dtype": "int64", "shape": [1], "names": None},
    }
    pst = {k: getattr(m, k) for k in ("task", "params", "seed", "source", "pst_version")}
    pst.update(dt=layout.dt, actions=list(layout.actions), init=list(layout.init))
    info = {
        "codebase_version": "v2.1",
        "fps": round(1 / layout.dt),
        "total_episodes": len(data.episodes),
        "total_frames": sum(len(e) for e in data.episodes),
        "chunks_size": 1000,
        "data_path": "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet",
        "features": features,
        "pst": pst,
    }
    (folder / "meta").mkdir(parents=True)
    (folder / "data/chunk-000").mkdir(parents=True)
    (folder / "meta/info.json").write_text(json.dumps(info))
    lines = []
    for i, e in enumerate(data.episodes):
        T = len(e)
        line = {"episode_index": i, "tasks": [m.task], "length": T, "init": e.init.tolist(), "success": e.success}
        lines.append(json.dumps({**line, "meta": e.meta}))
        o = e.obs
        table = pa.table(
            {
                "observation.state": _fixed(np.concatenate([o.ee, o.extras], 1)),
                "observation.environment_state": _fixed(
                    np.concatenate([o.entities.reshape(T, -1), o.targets.reshape(T, -1)], 1)
                ),
                "action": _fixed(e.actions),
                "next.reward": pa.array(e.rewards),
                "frame_index": pa.array(np.arange(T)),
                "episode_index": pa.array(np.full(T, i)),
            }
        )
        pq.write_table(table, folder / f"data/chunk-000/episode_{i:06d}.parquet")
    (folder / "meta/episodes.jsonl").write_text("\n".join(lines) + "\n")
    (folder / "meta/tasks.jsonl").write_text(json.dumps({"task_index": 0, "task": m.task}) + "\n")


def _fixed(values: np.ndarray) -> pa.Array:
    return pa.FixedSizeListArray.from_arrays(pa.array(values.reshape(-1)), values.shape[1])


def test_a_v21_folder_pst_exported_still_imports_exactly(tmp_path):
    source = tmp_path / "arm.mcap"
    _write(source, SE3, _episodes(SE3))
    data = read_dataset(source)
    _write_v21(tmp_path / "v21", data)
    _assert_same(import_lerobot(tmp_path / "v21"), data)


def test_cli_round_trip(tmp_path, capsys):
    layout = Layout(
        pose="SE2",
        entities=("block",),
        targets=("goal",),
        extras=(),
        actions=("x", "y"),
        init=("x", "y", "theta"),
        dt=0.1,
    )
    source = tmp_path / "pusht.mcap"
    _write(source, layout, _episodes(layout))
    assert main(["export", "lerobot", str(source), str(tmp_path / "lr")]) == 0
    assert "3 episodes, 13 steps" in capsys.readouterr().out
    assert main(["import", "lerobot", str(tmp_path / "lr"), "--out", str(tmp_path / "back.mcap")]) == 0
    _assert_same(read_dataset(tmp_path / "back.mcap"), read_dataset(source))
    # An existing, non-empty folder is never written into.
    assert main(["export", "lerobot", str(source), str(tmp_path / "lr")]) == 2
    assert "exists and is not an empty folder" in capsys.readouterr().err


def test_a_foreign_lerobot_dataset_imports_by_its_names(tmp_path):
    """A folder as LeRobot writes it (float32, no pst key, scalar next.success), pst's names."""
    (tmp_path / "meta").mkdir()
    (tmp_path / "data/chunk-000").mkdir(parents=True)
    info = {
        "codebase_version": "v2.0",
        "fps": 10,
        "chunks_size": 1000,
        "data_path": "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet",
        "features": {
            "observation.state": {"dtype": "float32", "shape": [3], "names": ["ee.x", "ee.y", "ee.theta"]},
            "observation.environment_state": {
                "dtype": "float32",
                "shape": [5],
                "names": ["block.x", "block.y", "block.theta", "goal.x", "goal.y"],
            },
            "action": {"dtype": "float32", "shape": [2], "names": ["x", "y"]},
        },
    }
    (tmp_path / "meta/info.json").write_text(json.dumps(info))
    (tmp_path / "meta/episodes.jsonl").write_text(json.dumps({"episode_index": 0, "tasks": ["push"], "length": 2}))
    (tmp_path / "meta/tasks.jsonl").write_text(json.dumps({"task_index": 0, "task": "push the T"}))
    f32 = pa.list_(pa.float32(), 3)
    table = pa.table(
        {
            "observation.state": pa.array([[1.5, 2.5, 0.25], [1.75, 2.5, 0.5]], type=f32),
            "observation.environment_state": pa.array([[3, 4, 0.5, 7, 8]] * 2, type=pa.list_(pa.float32(), 5)),
            "action": pa.array([[1, 2], [3, 4]], type=pa.list_(pa.float32(), 2)),
            "frame_index": pa.array([0, 1], type=pa.int64()),
            "next.success": pa.array([False, True]),
        }
    )
    pq.write_table(table, tmp_path / "data/chunk-000/episode_000000.parquet")
    data = import_lerobot(tmp_path)
    m = data.metadata
    assert (m.task, m.source, m.layout.dt, m.layout.entities, m.layout.targets) == (
        "push the T",
        "lerobot",
        0.1,
        ("block",),
        ("goal",),
    )
    (episode,) = data.episodes
    np.testing.assert_array_equal(episode.obs.ee, [[1.5, 2.5, 0.25], [1.75, 2.5, 0.5]])
    np.testing.assert_array_equal(episode.obs.targets, [[[7, 8]], [[7, 8]]])
    assert episode.success and episode.rewards.tolist() == [0.0, 0.0] and episode.init.shape == (0,)
    write_dataset(
        tmp_path / "x.mcap", data.episodes, layout=m.layout, task=m.task, params={}, seed=None, source=m.source
    )


@pytest.mark.parametrize(
    "edit, message",
    [
        (
            lambda info: info.update(codebase_version="v1.6"),
            "codebase_version 'v1.6'; pst reads LeRobotDataset v3.0 .* and v2.0/v2.1",
        ),
        (lambda info: info["features"]["observation.state"].update(names=["motors"]), "must start with the EE pose"),
        (lambda info: info["features"]["observation.state"].update(names=None), "has no list of names"),
    ],
)
def test_refused_folders_name_the_file(tmp_path, edit, message):
    layout = Layout(pose="SE2", entities=("block",), targets=(), extras=(), actions=("x", "y"), init=(), dt=0.1)
    _write(tmp_path / "d.mcap", layout, _episodes(layout, lengths=(2,)))
    out = export_lerobot(tmp_path / "d.mcap", tmp_path / "lr")
    info = json.loads((out / "meta/info.json").read_text())
    edit(info)
    (out / "meta/info.json").write_text(json.dumps(info))
    with pytest.raises(LeRobotFormatError, match=message) as err:
        import_lerobot(out)
    assert str(out / "meta/info.json") in str(err.value)


def test_a_short_parquet_file_is_refused(tmp_path):
    layout = Layout(pose="SE2", entities=(), targets=(), extras=(), actions=("x", "y"), init=(), dt=0.1)
    _write(tmp_path / "d.mcap", layout, _episodes(layout, lengths=(3,)))
    out = export_lerobot(tmp_path / "d.mcap", tmp_path / "lr")
    path = out / "data/chunk-000/file-000.parquet"
    pq.write_table(pq.read_table(path).slice(0, 2), path)
    with pytest.raises(LeRobotFormatError, match="2 rows, but the episodes metadata puts 3 steps"):
        import_lerobot(out)


def _rename_features(folder, renames: dict[str, str]) -> None:
    """The folder as a writer with other feature names would have written it."""
    info_path = folder / "meta/info.json"
    info = json.loads(info_path.read_text())
    info["features"] = {renames.get(k, k): v for k, v in info["features"].items()}
    info_path.write_text(json.dumps(info))
    for path in folder.glob("data/*/*.parquet"):
        table = pq.read_table(path)
        pq.write_table(table.rename_columns([renames.get(n, n) for n in table.column_names]), path)


def test_foreign_column_names_map_onto_pst_features(tmp_path, capsys):
    source = tmp_path / "arm.mcap"
    _write(source, SE3, _episodes(SE3))
    export_lerobot(source, tmp_path / "lr")
    renames = {"observation.state": "observation.ee_pose", "action": "action.ee", "next.reward": "reward"}
    _rename_features(tmp_path / "lr", renames)
    with pytest.raises(LeRobotFormatError, match=r"no 'observation.state' feature \(under another name: --column"):
        import_lerobot(tmp_path / "lr")
    _assert_same(import_lerobot(tmp_path / "lr", columns=renames), read_dataset(source))
    columns = [arg for pst, theirs in renames.items() for arg in ("--column", f"{pst}={theirs}")]
    assert main(["import", "lerobot", str(tmp_path / "lr"), "--out", str(tmp_path / "b.mcap"), *columns]) == 0
    _assert_same(read_dataset(tmp_path / "b.mcap"), read_dataset(source))
    with pytest.raises(ValueError, match="columns: pst reads the features .*; got observation.images"):
        import_lerobot(tmp_path / "lr", columns={"observation.images": "x"})
    with pytest.raises(SystemExit):
        main(["import", "lerobot", str(tmp_path / "lr"), "--out", str(tmp_path / "c.mcap"), "--column", "action"])
    assert "expected FEATURE=NAME, got 'action'" in capsys.readouterr().err
