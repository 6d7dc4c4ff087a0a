"""MCAP datasets: bit-exact round trips (SE(2) and SE(3)), atomic writes, clear errors on damage."""

from __future__ import annotations

import json
import os
from pathlib import Path

import jsonschema
import numpy as np
import pst._native as native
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

    def failing(fd):
        raise OSError("disk full")

    # The new file's bytes are written by then; only the rename would make them the dataset.
    monkeypatch.setattr(os, "fsync", failing)
    with pytest.raises(OSError, match="disk full"):
        write_dataset(path, episodes, layout=SE2, task="new", params={}, seed=0, source="x")
    monkeypatch.undo()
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


def test_newer_format_is_refused(tmp_path):
    path = tmp_path / "d.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="pst", library="a later pst")
        w.add_metadata("pst.dataset", {"format_version": str(ds.FORMAT_VERSION + 1)})
        w.finish()
    with pytest.raises(DatasetError, match=rf"d\.mcap: dataset format version {ds.FORMAT_VERSION + 1} is newer"):
        read_dataset(path)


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


def _plain_steps(path) -> list[dict]:
    """The step messages as the `mcap` package and `json` read them, without pst."""
    with open(path, "rb") as f:
        return [
            json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=["/pst/step"], log_time_order=False)
        ]


def _same_bits(got: np.ndarray, want: list) -> None:
    np.testing.assert_array_equal(got.view(np.uint64), np.asarray(want, np.float64).view(np.uint64))


@pytest.mark.parametrize("source", ["written here", "golden"])
def test_every_number_reads_as_plain_json_reads_it(tmp_path, source):
    """The Rust reader against `mcap` + `json` on the same file, bit for bit: on a file the Rust
    writer wrote (SE(3), so that every group is there) and on the golden file the Python writer wrote."""
    if source == "golden":
        path = Path(__file__).parents[1] / "fixtures" / "golden-pusht.mcap"
    else:
        rng = np.random.default_rng(1)
        episodes = [_random_episode(rng, SE3, T) for T in (3, 5)]
        path = write_dataset(tmp_path / "d.mcap", episodes, layout=SE3, task="t", params={}, seed=1, source="x")
    data = read_dataset(path)
    layout = data.metadata.layout
    messages = sorted(_plain_steps(path), key=lambda m: (m["episode"], m["step"]))
    assert len(messages) == sum(len(e) for e in data.episodes)
    for m in messages:
        episode, t = data.episodes[m["episode"]], m["step"]
        _same_bits(episode.obs.ee[t], m["ee"])
        _same_bits(episode.obs.entities[t], [m["entities"][n] for n in layout.entities])
        _same_bits(episode.obs.targets[t], [m["targets"][n] for n in layout.targets])
        _same_bits(episode.obs.extras[t], [m["extras"][n] for n in layout.extras])
        _same_bits(episode.actions[t], m["action"])
        _same_bits(episode.rewards[t : t + 1], [m["reward"]])


def test_dataset_error_is_the_native_class_and_says_what_is_wrong(written):
    path, data = written
    assert DatasetError is native.DatasetError and issubclass(DatasetError, ValueError)
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(DatasetError, match=rf"^{path}: truncated file"):
        read_dataset(path)
    damaged = bytearray(data)
    damaged[len(data) // 3] ^= 0x01
    path.write_bytes(bytes(damaged))
    with pytest.raises(DatasetError, match=rf"^{path}: corrupt file \(.*CRC mismatch\)"):
        read_dataset(path)


def _hand_written(path, steps: list[str], record: dict[str, str], encoding: str = "json") -> None:
    """A pst-like MCAP file written with the `mcap` package: valid CRCs around whatever messages."""
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="pst", library="test")
        step = w.register_channel("/pst/step", encoding, w.register_schema("pst.Step", "jsonschema", b"{}"))
        episode = w.register_channel("/pst/episode", "json", w.register_schema("pst.Episode", "jsonschema", b"{}"))
        for i, s in enumerate(steps):
            w.add_message(step, log_time=i, data=s.encode(), publish_time=i, sequence=i)
        w.add_message(
            episode,
            log_time=9,
            data=b'{"episode":0,"length":1,"init":[0,0,0],"success":true,"meta":{}}',
            publish_time=9,
        )
        w.add_metadata("pst.dataset", record)
        w.finish()


GOOD_STEP = '{"episode":0,"step":0,"ee":[1,2,3],"entities":{"block":[4,5,6]},"targets":{"goal":[7,8]},"extras":{},"action":[9,10],"reward":0.5}'


@pytest.mark.parametrize(
    ("step", "match"),
    [
        (GOOD_STEP.replace("[1,2,3]", "[1,2]"), r"message 0 on /pst/step .*ee: an array of 3 numbers"),
        (GOOD_STEP.replace("block", "cube"), r'entities: unknown name "cube"'),
        (GOOD_STEP.replace(',"reward":0.5', ""), r"missing field `reward`"),
        (GOOD_STEP[:40], r"not a valid pst.Step message"),
        (GOOD_STEP.replace('"step":0', '"step":1'), r"episode 0: step 1 is past its length 1"),
    ],
)
def test_garbled_messages_are_named(tmp_path, step, match):
    path = tmp_path / "d.mcap"
    record = {
        "format_version": "1", "task": "t", "params": "{}", "seed": "0", "source": "x", "pst_version": "0",
        "n_episodes": "1", "pose": "SE2", "pose_convention": "", "dt": "0.1", "entity_names": '["block"]',
        "target_names": '["goal"]', "extra_names": "[]", "action_names": '["x","y"]', "init_names": '["x","y","t"]',
    }  # fmt: skip
    _hand_written(path, [GOOD_STEP], record)
    assert read_dataset(path).episodes[0].rewards.tolist() == [0.5]
    _hand_written(path, [step], record)
    with pytest.raises(DatasetError, match=match):
        read_dataset(path)
    _hand_written(path, [GOOD_STEP], record, encoding="protobuf")
    with pytest.raises(DatasetError, match=r"not a pst dataset \(channel /pst/step: expected JSON messages"):
        read_dataset(path)


def test_the_bindings_refuse_arrays_in_another_order():
    """Regression: a Fortran-ordered array (what np.concatenate gives for broadcast episodes)
    passed as C-ordered would have written its numbers in the wrong places."""
    f = np.asfortranarray(np.arange(12.0).reshape(4, 3))
    arrays = native.DatasetArrays(
        task="t", params_json="{}", seed=0, source="x", pst_version="0", pose="SE2", entity_names=[],
        target_names=[], extra_names=[], action_names=["x"], init_names=[], dt=0.1,
        lengths=np.array([4]), ee=f, entities=np.zeros((4, 0, 3)), targets=np.zeros((4, 0, 2)),
        extras=np.zeros((4, 0)), actions=np.zeros((4, 1)), rewards=np.zeros(4), init=np.zeros((1, 0)),
        success=np.array([True]), meta_json=["{}"],
    )  # fmt: skip
    with pytest.raises(ValueError, match="ee: expected a C-contiguous float64 array"):
        native.dataset_write(arrays)
    with pytest.raises(ValueError, match=r"actions: expected shape \(N, D_a\) = \(4, 1\), got \(4, 2\)"):
        native.DatasetArrays(**{**_fields(arrays), "actions": np.zeros((4, 2))})


def _fields(arrays) -> dict:
    names = [n for n in dir(arrays) if not n.startswith("_") and n != "format_version"]
    return {n: getattr(arrays, n) for n in names}
