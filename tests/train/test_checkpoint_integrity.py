"""Checkpoints are verified: any damage is one `CheckpointError` naming the file, never a silent load.

Before (issue 11, defect 2), checkpoints carried no integrity check. One flipped byte inside
`last.pt` loaded silently with a changed weight; 4 KB of 0xFF loaded 1,024 NaN weights that
failed only at `act()`; a corrupted `last.pt` in a run directory was reused on resume and the
run reported finished; truncated files gave torch internals that did not name the file, and a
text file got torch's advice to load with `weights_only=False`.

Now every damage is one `CheckpointError` naming the path, and resuming falls back to
`prev.pt`, or trains the run again, and says so.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pytest
import torch
from pst.data.episode import Episode
from pst.policies import MLPConfig
from pst.train import Agent, TrainConfig, train
from pst.train.checkpoint import (
    CHECKPOINT_FORMAT,
    CheckpointError,
    load_checkpoint,
    load_resumable,
    save_checkpoint,
    state_digest,
)
from pst.transforms.observation import Observation
from pst.transforms.problem_space import ProblemSpace

TINY = MLPConfig(hidden_layers=1, hidden_dim=16)


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _episodes(n: int = 4, length: int = 10) -> list[Episode]:
    rng = np.random.default_rng(0)
    out = []
    for _ in range(n):
        ee = np.c_[rng.uniform(100, 400, (length, 2)), np.zeros(length)]
        block = np.tile(np.r_[rng.uniform(150, 350, 2), 0.3], (length, 1))
        obs = Observation(ee, block[:, None, :], np.tile([[[256.0, 256.0]]], (length, 1, 1)), np.zeros((length, 0)))
        out.append(Episode(obs, ee[:, :2] + 1.0, np.zeros(length), block[0].copy(), True))
    return out


SPACE = ProblemSpace("P", 2, "translation", "absolute", ("block",), ("goal",))


def _train(out: Path, epochs: int = 4):
    config = TrainConfig(policy=TINY, epochs=epochs, batch_size=8, checkpoint_every=2)
    return train(config, _episodes(), SPACE, out, seed=1, device="cpu", progress=False)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """A finished 4-epoch run: `last.pt` of epoch 4, `prev.pt` of epoch 2."""
    out = tmp_path_factory.mktemp("run")
    _train(out)
    return out


def _copy(run_dir: Path, tmp_path: Path) -> Path:
    out = tmp_path / "run"
    out.mkdir()
    for p in run_dir.iterdir():
        (out / p.name).write_bytes(p.read_bytes())
    return out


def _damaged_copies(path: Path, tmp_path: Path) -> dict[str, Path]:
    data = path.read_bytes()
    middle = len(data) // 2
    flipped = bytearray(data)
    flipped[middle] ^= 0x01
    blocked = bytearray(data)
    blocked[middle - 2048 : middle + 2048] = b"\xff" * 4096
    cases = {
        "truncated": data[: len(data) // 3],
        "truncated-tail": data[:-100],
        "flipped-byte": bytes(flipped),
        "0xff-block": bytes(blocked),
        "text": b"this is not a checkpoint\n",
        "empty": b"",
    }
    out = {}
    for name, content in cases.items():
        out[name] = tmp_path / f"{name}.pt"
        out[name].write_bytes(content)
    return out


def test_the_run_keeps_last_and_previous_checkpoints(run_dir: Path):
    assert sorted(p.name for p in run_dir.iterdir()) == ["last.pt", "prev.pt", "run.json"]
    assert load_checkpoint(run_dir / "last.pt")["epoch"] == 4
    assert load_checkpoint(run_dir / "prev.pt")["epoch"] == 2
    assert torch.load(run_dir / "last.pt", weights_only=True)["format"] == CHECKPOINT_FORMAT


@pytest.mark.parametrize("damage", ["truncated", "truncated-tail", "flipped-byte", "0xff-block", "text", "empty"])
def test_every_damaged_checkpoint_is_one_error_naming_the_path(run_dir: Path, tmp_path: Path, damage: str):
    path = _damaged_copies(run_dir / "last.pt", tmp_path)[damage]
    with pytest.raises(CheckpointError, match=str(path)) as err:
        load_checkpoint(path)
    assert "weights_only=False" not in str(err.value)
    with pytest.raises(CheckpointError, match=str(path)):
        Agent.from_checkpoint(path, device="cpu")


def test_a_flipped_byte_in_every_region_of_the_file_is_caught(run_dir: Path, tmp_path: Path):
    """Every 97th byte flipped in turn (about 60 files): each is refused; none loads altered."""
    data = (run_dir / "last.pt").read_bytes()
    path = tmp_path / "x.pt"
    loaded_equal = 0
    for offset in range(0, len(data), max(1, len(data) // 60)):
        flipped = bytearray(data)
        flipped[offset] ^= 0x10
        path.write_bytes(bytes(flipped))
        try:
            state = load_checkpoint(path)
        except CheckpointError:
            continue
        # A flip in bytes torch never reads (zip padding, a name's case in a header it skips)
        # may load, but then only ever as exactly the saved state.
        assert state_digest(state) == state_digest(load_checkpoint(run_dir / "last.pt"))
        loaded_equal += 1
    assert loaded_equal < 10


def test_a_weight_block_overwritten_with_0xff_is_caught_before_acting(run_dir: Path, tmp_path: Path):
    data = bytearray((run_dir / "last.pt").read_bytes())
    state = torch.load(run_dir / "last.pt", weights_only=True)
    first = next(iter(state["model"].values()))
    raw = first.numpy().tobytes()
    at = bytes(data).index(raw[:64])
    data[at : at + 256] = b"\xff" * 256
    path = tmp_path / "nan.pt"
    path.write_bytes(bytes(data))
    # torch alone loads it, with NaN weights: the damage is really there.
    assert torch.isnan(next(iter(torch.load(path, weights_only=True)["model"].values()))).any()
    with pytest.raises(CheckpointError, match="do not match the SHA-256"):
        load_checkpoint(path)


def test_a_state_changed_after_saving_is_refused(tmp_path: Path, run_dir: Path):
    state = torch.load(run_dir / "last.pt", weights_only=True)
    name = next(iter(state["model"]))
    state["model"][name] = state["model"][name] + 1e-6  # saved with the old digest
    torch.save(state, tmp_path / "edited.pt")
    with pytest.raises(CheckpointError, match="damaged"):
        load_checkpoint(tmp_path / "edited.pt")


def test_the_digest_sees_every_kind_of_value():
    base = {"a": torch.zeros(3), "b": [1, 2.0, "x", None, True], "c": {"d": (1,)}}
    digest = state_digest(base)
    for changed in (
        {**base, "a": torch.zeros(3, dtype=torch.float64)},
        {**base, "a": torch.zeros(1, 3)},
        {**base, "a": torch.tensor([0.0, 0.0, 1e-30])},
        {**base, "b": [1, 2, "x", None, True]},  # 2.0 -> 2
        {**base, "b": [1, 2.0, "x", None, 1]},  # True -> 1
        {**base, "c": {"d": [1]}},  # tuple -> list
        {"c": base["c"], "a": base["a"], "b": base["b"]},  # key order
    ):
        assert state_digest(changed) != digest
    assert state_digest({"a": torch.zeros(3), "b": [1, 2.0, "x", None, True], "c": {"d": (1,)}}) == digest


def test_resume_with_a_damaged_last_falls_back_to_prev_and_says_so(run_dir: Path, tmp_path: Path, caplog):
    out = _copy(run_dir, tmp_path)
    finished = json.loads((out / "run.json").read_text())["losses"]
    data = bytearray((out / "last.pt").read_bytes())
    data[len(data) // 2] ^= 0xFF
    (out / "last.pt").write_bytes(bytes(data))
    with caplog.at_level(logging.WARNING, logger="pst.train"):
        result = _train(out)
    text = caplog.text
    assert "last.pt" in text and "damaged" in text and "resuming from the previous checkpoint prev.pt (epoch 2)" in text
    # Epochs 3 and 4 were trained again from epoch 2, bit-identical on the CPU.
    assert result.resumed_from == 2 and list(result.losses) == finished
    assert load_checkpoint(out / "last.pt")["epoch"] == 4
    assert (out / "last.pt.damaged").exists()


def test_resume_with_both_damaged_trains_again_from_scratch_and_says_so(run_dir: Path, tmp_path: Path, caplog):
    out = _copy(run_dir, tmp_path)
    finished = json.loads((out / "run.json").read_text())["losses"]
    (out / "last.pt").write_bytes(b"\xff" * 4096)
    (out / "prev.pt").write_bytes((out / "prev.pt").read_bytes()[:500])
    with caplog.at_level(logging.WARNING, logger="pst.train"):
        result = _train(out)
    assert "no intact checkpoint left; training this run again from scratch" in caplog.text
    assert result.resumed_from == 0 and list(result.losses) == finished
    assert load_checkpoint(out / "last.pt")["epoch"] == 4


def test_a_finished_run_with_a_damaged_last_is_not_reported_finished_from_it(run_dir: Path, tmp_path: Path, caplog):
    """prev.pt of a finished run is the final epoch's when no later checkpoint was due."""
    out = _copy(run_dir, tmp_path)
    (out / "prev.pt").write_bytes((out / "last.pt").read_bytes())
    (out / "last.pt").write_bytes(b"PK\x03\x04 damaged")
    with caplog.at_level(logging.WARNING, logger="pst.train"):
        result = _train(out)
    assert "resuming from the previous checkpoint prev.pt (epoch 4)" in caplog.text
    # Nothing was left to train, and the run's checkpoint is intact again: an agent acts from it.
    assert result.resumed_from == 4 and result.steps == 0
    assert load_checkpoint(result.checkpoint)["epoch"] == 4
    Agent.from_checkpoint(result.checkpoint, device="cpu")


def test_a_crash_between_the_rotation_and_the_rename_resumes_from_prev(run_dir: Path, tmp_path: Path, caplog):
    out = _copy(run_dir, tmp_path)
    (out / "last.pt").unlink()  # as left by a crash after last.pt -> prev.pt
    with caplog.at_level(logging.WARNING, logger="pst.train"):
        result = _train(out)
    assert result.resumed_from == 2 and "prev.pt (epoch 2)" in caplog.text


def test_a_checkpoint_of_another_run_is_still_refused_not_replaced(run_dir: Path, tmp_path: Path):
    out = _copy(run_dir, tmp_path)
    config = TrainConfig(policy=TINY, epochs=4, batch_size=8, checkpoint_every=2)
    with pytest.raises(ValueError, match="belongs to another run"):
        train(config, _episodes(), SPACE, out, seed=2, device="cpu", progress=False)
    assert load_checkpoint(out / "last.pt")["seed"] == 1


def test_format_1_checkpoints_load_unverified_with_a_warning(run_dir: Path, tmp_path: Path, caplog):
    state = load_checkpoint(run_dir / "last.pt")
    torch.save({**state, "format": 1}, tmp_path / "old.pt")
    with caplog.at_level(logging.WARNING, logger="pst.train"):
        assert load_checkpoint(tmp_path / "old.pt")["epoch"] == 4
    assert "format-1" in caplog.text and "unverified" in caplog.text


def test_save_then_load_round_trips_and_rotates(tmp_path: Path, run_dir: Path):
    state = load_checkpoint(run_dir / "last.pt")
    last, prev = tmp_path / "last.pt", tmp_path / "prev.pt"
    save_checkpoint({**state, "epoch": 1}, last, previous=prev)
    assert not prev.exists()
    save_checkpoint({**state, "epoch": 2}, last, previous=prev)
    assert load_checkpoint(last)["epoch"] == 2 and load_checkpoint(prev)["epoch"] == 1
    assert load_resumable(last, prev)["epoch"] == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["last.pt", "prev.pt"]


@pytest.mark.parametrize(
    "state",
    [{"format": 1}, {"format": 1, "train_config": {}, "space": {}}, {"format": 2, "payload": {}}],
)
def test_a_checkpoint_dict_with_missing_keys_is_a_checkpoint_error(tmp_path, state):
    path = tmp_path / "partial.pt"
    torch.save(state, path)
    with pytest.raises(CheckpointError, match=f"{path}.*missing") as err:
        load_checkpoint(path)
    assert not isinstance(err.value, KeyError)
