"""MCAP datasets: bit-exact round trips (SE(2) and SE(3)), atomic writes, clear errors on damage."""

from __future__ import annotations

import json
import os

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer
from pst.data import dataset as ds
from pst.data.dataset import DatasetError, Layout, read_dataset, write_dataset
from pst.data.episode import Episode
from pst.transforms.observation import Observation

SE2 = Layout("SE2", ("block",), ("goal",), (), ("x", "y"), ("x", "y", "theta"), 0.1)
SE3 = Layout("SE3", ("cube", "peg"), ("goal",), ("gripper",), ("x", "y", "z", "grip"), ("x", "y"), 0.0125)


def _random_episode(rng: np.random.Generator, layout: Layout, T: int) -> Episode:
    K, F, E = len(layout.entities), len(layout.targets), len(layout.extras)
    # Values spanning many binades, negative zero and subnormals: a decimal encoding must keep every bit.
    scale = 10.0 ** rng.integers(-300, 300, size=(T, 1))
    ee = rng.normal(size=(T, layout.pose_dim)) * scale
    ee[0, 0] = -0.0
    ee[0, 1] = 5e-324
    return Episode(
        obs=Observation(
            ee=ee,
            entities=rng.normal(size=(T, K, layout.pose_dim)),
            targets=np.broadcast_to(rng.normal(size=(F, layout.point_dim)), (T, F, layout.point_dim)),
            extras=rng.random(size=(T, E)),
        ),
        actions=rng.normal(size=(T, len(layout.actions))) * 1e3,
        rewards=-rng.random(T) * 500,
        init=rng.normal(size=len(layout.init)),
        success=bool(rng.random() < 0.5),
        meta={"expert_seed": int(rng.integers(1 << 31)), "note": "ü"},
    )


def _assert_same(a: Episode, b: Episode) -> None:
    for got, want in (
        (b.obs.ee, a.obs.ee),
        (b.obs.entities, a.obs.entities),
        (b.obs.targets, a.obs.targets),
        (b.obs.extras, a.obs.extras),
        (b.actions, a.actions),
        (b.rewards, a.rewards),
        (b.init, a.init),
    ):
        assert got.dtype == np.float64 and got.shape == np.shape(want)
        # Bit patterns, so that -0.0 vs 0.0 and the last ulp count.
        np.testing.assert_array_equal(got.view(np.uint64), np.asarray(want, np.float64).view(np.uint64))
    assert b.success == a.success and b.meta == a.meta


@pytest.mark.parametrize("layout", [SE2, SE3], ids=["SE2", "SE3"])
def test_round_trip_is_bit_exact(tmp_path, layout):
    rng = np.random.default_rng(3)
    episodes = [_random_episode(rng, layout, T) for T in (1, 7, 30)]
    path = write_dataset(
        tmp_path / "d.mcap", episodes, layout=layout, task="t", params={"r": [32, 180]}, seed=5, source="test"
    )
    data = read_dataset(path)
    assert len(data.episodes) == 3
    for a, b in zip(episodes, data.episodes):
        _assert_same(a, b)
    meta = data.metadata
    assert (meta.task, meta.params, meta.seed, meta.source, meta.layout) == ("t", {"r": [32, 180]}, 5, "test", layout)


def test_empty_dataset_and_no_seed_round_trip(tmp_path):
    write_dataset(tmp_path / "e.mcap", [], layout=SE2, task="t", params={}, seed=None, source="teleop")
    data = read_dataset(tmp_path / "e.mcap")
    assert data.episodes == [] and data.metadata.seed is None and data.metadata.source == "teleop"


def test_file_is_self_describing_for_plain_mcap_readers(tmp_path):
    """Without pst: the mcap package finds the metadata, and every message validates against its schema."""
    rng = np.random.default_rng(0)
    write_dataset(
        tmp_path / "d.mcap", [_random_episode(rng, SE3, 4)], layout=SE3, task="t", params={}, seed=1, source="x"
    )
    with open(tmp_path / "d.mcap", "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "pst"
        (record,) = [m for m in reader.iter_metadata() if m.name == "pst.dataset"]
        assert json.loads(record.metadata["entity_names"]) == ["cube", "peg"]
        assert record.metadata["pose"] == "SE3" and "qw, qx, qy, qz" in record.metadata["pose_convention"]
        topics, schemas = [], {}
        for schema, channel, message in reader.iter_messages():
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
            schemas[channel.topic] = json.loads(schema.data)
            jsonschema.validate(json.loads(message.data), schemas[channel.topic])
            topics.append(channel.topic)
    assert topics == ["/pst/step"] * 4 + ["/pst/episode"]
    # The schema pins every length: an SE(3) step with a 3-number pose is invalid.
    good = {
        "episode": 0,
        "step": 0,
        "ee": [0.0] * 7,
        "entities": {"cube": [0.0] * 7, "peg": [0.0] * 7},
        "targets": {"goal": [0.0] * 3},
        "extras": {"gripper": 1.0},
        "action": [0.0] * 4,
        "reward": 0.0,
    }
    jsonschema.validate(good, schemas["/pst/step"])
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({**good, "ee": [0.0] * 3}, schemas["/pst/step"])
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({**good, "entities": {"cube": [0.0] * 7}}, schemas["/pst/step"])


def test_log_times_follow_dt_across_episodes(tmp_path):
    rng = np.random.default_rng(0)
    write_dataset(
        tmp_path / "d.mcap",
        [_random_episode(rng, SE2, n) for n in (2, 3)],
        layout=SE2,
        task="t",
        params={},
        seed=0,
        source="x",
    )
    with open(tmp_path / "d.mcap", "rb") as f:
        times = [m.log_time for _, c, m in make_reader(f).iter_messages(topics=["/pst/step"], log_time_order=False)]
    assert times == [0, 100_000_000, 200_000_000, 300_000_000, 400_000_000]


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (
            lambda e: Episode(e.obs, e.actions[:, :1], e.rewards, e.init, e.success),
            r"episodes\[1\]\.actions: expected shape \(T, D_a\)",
        ),
        (lambda e: Episode(e.obs, e.actions, e.rewards, e.init[:2], e.success), r"episodes\[1\]\.init"),
        (lambda e: Episode(e.obs[:-1], e.actions, e.rewards, e.init, e.success), r"episodes\[1\]\.obs\.ee"),
        (lambda e: Episode(e.obs, e.actions * np.nan, e.rewards, e.init, e.success), r"non-finite"),
        (lambda e: Episode(e.obs, e.actions, e.rewards, e.init, 1), r"episodes\[1\]\.success"),
        (lambda e: Episode(e.obs, e.actions, e.rewards, e.init, True, {"x": object()}), r"episodes\[1\]\.meta"),
        (lambda e: Episode(e.obs[:0], e.actions[:0], e.rewards[:0], e.init, True), r"at least one step"),
    ],
)
def test_bad_episode_raises_naming_it_and_writes_nothing(tmp_path, change, match):
    rng = np.random.default_rng(0)
    good = _random_episode(rng, SE2, 5)
    with pytest.raises(ValueError, match=match):
        write_dataset(tmp_path / "d.mcap", [good, change(good)], layout=SE2, task="t", params={}, seed=0, source="x")
    assert os.listdir(tmp_path) == []


def test_bad_layout_and_seed():
    with pytest.raises(ValueError, match="layout.pose"):
        Layout("SE4", (), (), (), ("x",), (), 0.1)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="layout.entities"):
        Layout("SE2", ("a", "a"), (), (), ("x",), (), 0.1)
    with pytest.raises(ValueError, match="layout.dt"):
        Layout("SE2", (), (), (), ("x",), (), 0.0)
    with pytest.raises(ValueError, match="seed"):
        write_dataset("/nonexistent/x.mcap", [], layout=SE2, task="t", params={}, seed=1.5, source="x")  # type: ignore[arg-type]


def test_failure_mid_write_leaves_old_file_and_no_temp(tmp_path, monkeypatch):
    rng = np.random.default_rng(0)
    episodes = [_random_episode(rng, SE2, 5) for _ in range(3)]
    path = write_dataset(tmp_path / "d.mcap", episodes[:1], layout=SE2, task="old", params={}, seed=0, source="x")
    before = path.read_bytes()
    calls = 0
    original = Writer.add_message

    def failing(self, *args, **kwargs):
        nonlocal calls
        calls += 1
        if calls == 8:
            raise OSError("disk full")
        return original(self, *args, **kwargs)

    monkeypatch.setattr(Writer, "add_message", failing)
    with pytest.raises(OSError, match="disk full"):
        write_dataset(path, episodes, layout=SE2, task="new", params={}, seed=0, source="x")
    assert calls == 8
    assert os.listdir(tmp_path) == ["d.mcap"] and path.read_bytes() == before
    assert read_dataset(path).metadata.task == "old"


@pytest.fixture
def written(tmp_path):
    rng = np.random.default_rng(0)
    path = write_dataset(
        tmp_path / "d.mcap",
        [_random_episode(rng, SE2, 50) for _ in range(4)],
        layout=SE2,
        task="t",
        params={},
        seed=0,
        source="x",
    )
    return path, path.read_bytes()


@pytest.mark.parametrize("keep", [0.0, 0.1, 0.5, 0.9, 0.999])
def test_truncated_file_raises_naming_it(written, keep):
    path, data = written
    path.write_bytes(data[: int(len(data) * keep)])
    with pytest.raises(DatasetError, match=str(path)):
        read_dataset(path)


def test_every_flipped_byte_region_is_detected(written):
    """Flip one byte at many offsets through the file: each damaged copy must fail, none may read back."""
    path, data = written
    for offset in np.linspace(8, len(data) - 9, 40).astype(int):
        damaged = bytearray(data)
        damaged[offset] ^= 0x5A
        path.write_bytes(bytes(damaged))
        with pytest.raises(DatasetError, match=str(path)):
            read_dataset(path)


def test_other_mcap_is_not_a_dataset(tmp_path):
    path = tmp_path / "other.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="x")
        w.finish()
    with pytest.raises(DatasetError, match=r"other\.mcap.*not a pst dataset"):
        read_dataset(path)
    path.write_bytes(b"not an mcap at all")
    with pytest.raises(DatasetError, match=r"other\.mcap"):
        read_dataset(path)


def test_newer_format_is_refused(tmp_path, monkeypatch):
    monkeypatch.setattr(ds, "FORMAT_VERSION", 2)
    write_dataset(tmp_path / "d.mcap", [], layout=SE2, task="t", params={}, seed=0, source="x")
    monkeypatch.setattr(ds, "FORMAT_VERSION", 1)
    with pytest.raises(DatasetError, match="newer"):
        read_dataset(tmp_path / "d.mcap")


def test_missing_file_is_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_dataset(tmp_path / "nope.mcap")


@pytest.mark.parametrize(
    "layout",
    [
        Layout("SE2", ("block",), (), (), ("x", "y"), ("x", "y", "theta"), 0.1),
        Layout("SE3", (), (), (), ("x", "y", "z"), ("x",), 0.1),
    ],
    ids=["no-targets", "no-entities-targets-extras"],
)
def test_empty_groups_round_trip(tmp_path, layout):
    """Regression: a layout without targets wrote fine but read back targets of shape (T, 0)."""
    rng = np.random.default_rng(3)
    episodes = [_random_episode(rng, layout, T) for T in (1, 4)]
    path = write_dataset(tmp_path / "empty.mcap", episodes, layout=layout, task="t", params={}, seed=0, source="test")
    back = read_dataset(path).episodes
    for a, b in zip(episodes, back):
        _assert_same(a, b)
