"""What `pst import lerobot` does with a damaged or inconsistent folder: every malformed
info.json or episodes metadata is one clear error naming the user's file (exit 2), never a
KeyError, ZeroDivisionError or TypeError; metadata that disagrees with the data (a repeated or
missing episode, a wrong length, a column's dtype, a bool read as a number, "success": "false")
is refused instead of imported wrong; a flipped byte in an exported parquet file is refused by
its page checksums or changes nothing."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from pst.cli import main
from pst.data.dataset import Layout, read_dataset, write_dataset
from pst.data.lerobot import LeRobotFormatError, export_lerobot, import_lerobot

from tests.data.test_lerobot import _assert_same, _episodes, _write_v21

LAYOUT = Layout(pose="SE2", entities=("block",), targets=("goal",), extras=(), actions=("x", "y"), init=("x",), dt=0.1)
INFO, EPISODES, DATA = "meta/info.json", "meta/episodes/chunk-000/file-000.parquet", "data/chunk-000/file-000.parquet"
EPISODES_DIR = "meta/episodes"


def _dataset(path: Path, lengths=(4, 2, 3)) -> None:
    write_dataset(path, _episodes(LAYOUT, lengths), layout=LAYOUT, task="t", params={}, seed=None, source="test")


@pytest.fixture
def v3(tmp_path) -> Path:
    _dataset(tmp_path / "d.mcap")
    return export_lerobot(tmp_path / "d.mcap", tmp_path / "lr")


@pytest.fixture
def v21(tmp_path) -> Path:
    _dataset(tmp_path / "d.mcap")
    _write_v21(tmp_path / "lr", read_dataset(tmp_path / "d.mcap"))
    return tmp_path / "lr"


def _edit_json(path: Path, edit) -> None:
    value = json.loads(path.read_text())
    path.write_text(json.dumps(edit(value)))


def _set(key, value):
    def edit(record):
        record[key] = value
        return record

    return edit


def _drop(key):
    def edit(record):
        del record[key]
        return record

    return edit


def _state(key, value):
    def edit(info):
        info["features"]["observation.state"][key] = value
        return info

    return edit


def _pst(key, value):
    def edit(info):
        info["features"]["observation.state"]["pst"][key] = value
        return info

    return edit


def _refused(folder: Path, culprit: str, message: str, capsys) -> None:
    """The CLI refuses `folder` with exit 2, one line naming the file `culprit` and matching `message`."""
    assert main(["import", "lerobot", str(folder), "--out", str(folder.parent / "out.mcap")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unexpected" not in err, err
    assert str(folder / culprit) in err, err
    assert __import__("re").search(message, err), err
    assert not (folder.parent / "out.mcap").exists()


INFO_EDITS = [
    (lambda info: [], "a JSON array where an object belongs"),
    (lambda info: "v3.0", "a JSON string where an object belongs"),
    (_drop("fps"), "no 'fps'"),
    (_set("fps", 0), "'fps' is 0; expected a positive number"),
    (_set("fps", -10), "'fps' is -10"),
    (_set("fps", "10"), "'fps' is '10'; expected int or float"),
    (_set("fps", True), "'fps' is True"),
    (_drop("codebase_version"), "codebase_version None; pst reads LeRobotDataset v3.0"),
    (_set("features", []), "'features' is \\[\\]; expected dict"),
    (_drop("features"), "no 'features'"),
    (lambda info: {**info, "features": {**info["features"], "action": 3}}, "feature 'action' is not an object"),
    (_drop("total_episodes"), "no 'total_episodes'"),
    (_set("total_episodes", "3"), "'total_episodes' is '3'; expected int"),
    (_set("total_episodes", 4), "holds episode indices .* but .*info.json says 4 episodes"),
    (_set("total_frames", -1), "'total_frames' is -1; expected at least 0"),
    (_set("total_frames", 10), "total_frames is 10, but the lengths in .*meta/episodes sum to 9"),
    (_set("data_path", 7), "'data_path' is 7; expected str"),
    (_set("data_path", "data/{nope}.parquet"), "data_path 'data/{nope}.parquet' is not a path template"),
    (_state("names", [1, 2, 3]), "names are not a list of strings"),
    (_state("names", None), "has no list of names"),
    (_state("pst", []), "'pst' is \\[\\]; expected dict"),
    (_pst("dt", "0.1"), "'dt' is '0.1'"),
    (_pst("dt", 0), "layout.dt: expected a positive number"),
    (_pst("actions", "xy"), "'actions' is 'xy'; expected list"),
    (_pst("actions", ["x", "x"]), "layout.actions: names must be unique"),
    (_pst("seed", "3"), "'seed' is '3'"),
    (_pst("params", None), "'params' is None; expected dict"),
    (lambda info: {**info, "features": {k: v for k, v in info["features"].items() if k != "action"}}, "no 'action'"),
]


@pytest.mark.parametrize("edit, message", INFO_EDITS)
def test_a_malformed_v3_info_json_is_refused_naming_it(v3, edit, message, capsys):
    _edit_json(v3 / INFO, edit)
    _refused(v3, INFO, message, capsys)


def _line(index: int, edit):
    def lines(text: str) -> str:
        rows = [json.loads(line) for line in text.splitlines()]
        rows[index] = edit(rows[index])
        return "".join(json.dumps(row) + "\n" for row in rows)

    return lines


V21_EDITS = [
    (INFO, _set("chunks_size", 0), "'chunks_size' is 0; expected at least 1"),
    (INFO, _set("chunks_size", "1000"), "'chunks_size' is '1000'"),
    (INFO, _set("pst", "x"), "'pst' is 'x'; expected dict"),
    ("meta/episodes.jsonl", _line(1, _drop("length")), ":2: no 'length'"),
    ("meta/episodes.jsonl", _line(1, _set("length", "2")), ":2: 'length' is '2'; expected int"),
    ("meta/episodes.jsonl", _line(1, _set("length", 0)), ":2: 'length' is 0; expected at least 1"),
    ("meta/episodes.jsonl", _line(0, _set("success", "false")), ":1: 'success' is 'false'; expected bool"),
    ("meta/episodes.jsonl", _line(0, _set("success", 1)), ":1: 'success' is 1; expected bool"),
    ("meta/episodes.jsonl", _line(2, _set("episode_index", -1)), ":3: 'episode_index' is -1"),
    ("meta/episodes.jsonl", _line(0, _drop("episode_index")), ":1: no 'episode_index'"),
    ("meta/episodes.jsonl", _line(0, _set("init", "x")), "the episode's 'init' is 'x'"),
    ("meta/episodes.jsonl", _line(0, _set("meta", [])), "the episode's 'meta' is \\[\\]"),
    ("meta/episodes.jsonl", lambda text: text + "[]\n", ":4: not a JSON object"),
    ("meta/episodes.jsonl", lambda text: text + "{\n", ":4: not JSON"),
    # A repeated or a deleted line would change the number of episodes imported.
    (
        "meta/episodes.jsonl",
        lambda text: text + text.splitlines(keepends=True)[1],
        "holds episode indices 4 \\(0, 1, 1, 2\\), but .*info.json says 3 episodes",
    ),
    (
        "meta/episodes.jsonl",
        lambda text: "".join(text.splitlines(keepends=True)[:2]),
        "holds episode indices 2 \\(0, 1\\), but .*info.json says 3 episodes",
    ),
]


@pytest.mark.parametrize("culprit, edit, message", V21_EDITS)
def test_a_malformed_v21_folder_is_refused_naming_the_file(v21, culprit, edit, message, capsys):
    path = v21 / culprit
    if culprit == INFO:
        _edit_json(path, edit)
    else:
        path.write_text(edit(path.read_text()))
    where = culprit if "episode's" not in message else "data/chunk-000/episode_000000.parquet"
    _refused(v21, where, message, capsys)


def test_a_v21_episode_file_too_many_or_missing_is_refused(v21, capsys):
    extra = v21 / "data/chunk-000/episode_000003.parquet"
    extra.write_bytes((v21 / "data/chunk-000/episode_000000.parquet").read_bytes())
    _refused(v21, "data", "holds 4 parquet files, but .* lists 3 episodes", capsys)
    extra.unlink()
    (v21 / "data/chunk-000/episode_000001.parquet").unlink()
    _refused(v21, "data", "holds 2 parquet files", capsys)


def _edit_table(path: Path, edit) -> None:
    pq.write_table(edit(pq.read_table(path)), path)


def _rows(edit):
    """An edit of the episodes metadata as a list of row dicts."""
    return lambda table: pa.Table.from_pylist(edit(table.to_pylist()), schema=table.schema)


def _episode_row(index: int, **changes):
    def edit(rows):
        rows[index] = {**rows[index], **changes}
        return rows

    return _rows(edit)


def _replace_column(name: str, values: pa.Array):
    return lambda table: table.set_column(table.column_names.index(name), name, values)


EPISODES_EDITS = [
    # A repeated or a deleted row would change the number of episodes imported.
    (
        EPISODES_DIR,
        _rows(lambda rows: rows + rows[1:2]),
        "holds episode indices \\[0, 1, 1, 2\\] \\(4\\), but .* 3 episodes",
    ),
    (EPISODES_DIR, _rows(lambda rows: rows[:1] + rows[2:]), "holds episode indices \\[0, 2\\] \\(2\\)"),
    (EPISODES, _episode_row(1, length=1), "row 1: dataset_from_index..dataset_to_index is 4..6, but length 1"),
    (EPISODES_DIR, _episode_row(1, length=3, dataset_to_index=7), "total_frames is 9, but .* sum to 10"),
    (EPISODES, lambda t: t.drop_columns(["dataset_from_index"]), "row 0: no 'dataset_from_index'"),
    (EPISODES, _replace_column("pst/success", pa.array(["false", "true", "false"])), "'pst/success' is 'false'"),
    (EPISODES, _replace_column("pst/meta", pa.array(["{", "{}", "{}"])), "row 0: pst/meta is not JSON"),
    (EPISODES, _replace_column("length", pa.array([4.0, 2.0, 3.0])), "row 0: 'length' is 4.0; expected int"),
    (DATA, lambda t: pa.concat_tables([t, t.slice(0, 1)]), "10 rows, but the episodes metadata puts 9 steps"),
    (DATA, _replace_column("index", pa.array(np.arange(9)[::-1])), "episode 0's 'index' column is not"),
    (DATA, _replace_column("frame_index", pa.array(np.zeros(9, dtype=np.int64))), "frame_index is not 0..3"),
    (DATA, _replace_column("episode_index", pa.array(np.zeros(9, dtype=np.int64))), "episode 0 has 9 rows"),
    # A declared column the file lacks (a flipped byte in its name) is damage, not zero rewards.
    (
        DATA,
        lambda t: t.rename_columns(["next.rewarf" if n == "next.reward" else n for n in t.column_names]),
        "no column 'next.reward', which info.json declares",
    ),
    # dtypes: a column must hold what info.json declares, and a number column no bools.
    (DATA, _replace_column("next.reward", pa.array(np.ones(9, dtype=np.float32))), "holds float32, but info.json"),
    (DATA, _replace_column("action", pa.array([[1.0, 2.0]] * 9, pa.list_(pa.float32(), 2))), "holds float32, but"),
    (DATA, _replace_column("next.reward", pa.array([1.0] * 8 + [None])), "'next.reward' has 1 missing values"),
]


@pytest.mark.parametrize("culprit, edit, message", EPISODES_EDITS)
def test_v3_metadata_that_disagrees_with_the_data_is_refused(v3, culprit, edit, message, capsys):
    _edit_table(v3 / (EPISODES if culprit == EPISODES_DIR else culprit), edit)
    _refused(v3, culprit, message, capsys)


@pytest.mark.parametrize(
    "feature, values, message",
    [
        (
            "action",
            pa.array([[True, False]] * 9, pa.list_(pa.bool_(), 2)),
            "'action' holds bool; pst reads it as numbers",
        ),
        ("next.reward", pa.array([True] * 9), "'next.reward' holds bool; pst reads it as numbers"),
        ("next.success", pa.array(np.zeros(9, dtype=np.int64)), "'next.success' holds int64; pst reads it as bool"),
        ("observation.state", pa.array([["a", "b", "c"]] * 9), "holds string; pst reads it as numbers"),
    ],
)
def test_a_column_of_the_wrong_kind_is_refused_even_when_declared(v3, feature, values, message, capsys):
    """A bool column would import as 0/1, an integer success as True for any non-zero value."""
    _edit_table(v3 / EPISODES, lambda t: t.drop_columns(["pst/success"]))  # success from next.success, then
    _edit_table(v3 / DATA, _replace_column(feature, values))
    dtype = "bool" if pa.types.is_boolean(values.type) or feature == "action" else None
    dtype = dtype or ("string" if feature == "observation.state" else "int64")
    _edit_json(v3 / INFO, lambda info: {**info, "features": {**info["features"], feature: {
        **info["features"][feature], "dtype": dtype}}})  # fmt: skip
    _refused(v3, DATA, message, capsys)


def test_a_data_file_no_episode_refers_to_is_refused(v3, capsys):
    stray = v3 / "data/chunk-000/file-001.parquet"
    stray.write_bytes((v3 / DATA).read_bytes())
    _refused(v3, "data/chunk-000/file-001.parquet", "a data file no episode of meta/episodes refers to", capsys)


def test_missing_files_are_refused_naming_them(v3, capsys):
    (v3 / DATA).unlink()
    _refused(v3, DATA, "missing", capsys)
    (v3 / EPISODES).unlink()
    _refused(v3, "meta/episodes", "no parquet files; not a LeRobotDataset v3.0 folder", capsys)
    (v3 / INFO).write_text("{")
    _refused(v3, INFO, "not JSON", capsys)


def _flip_sample(path: Path, n: int, seed: int = 0) -> list[int]:
    """`n` byte offsets inside the column data of a parquet file (its pages, not the footer)."""
    meta = pq.read_metadata(path)
    spans = []
    for g in range(meta.num_row_groups):
        for c in range(meta.num_columns):
            chunk = meta.row_group(g).column(c)
            start = chunk.dictionary_page_offset if chunk.has_dictionary_page else chunk.data_page_offset
            spans += range(start, start + chunk.total_compressed_size)
    return sorted(np.random.default_rng(seed).choice(spans, size=min(n, len(spans)), replace=False).tolist())


@pytest.mark.parametrize("culprit", [DATA, EPISODES])
def test_a_flipped_byte_in_an_export_is_refused_or_harmless(tmp_path, culprit):
    """The page checksums that export writes are verified on import: a flipped byte in a page is
    refused naming the file; the only flips that import are in bytes that no value depends on
    (page statistics, which import does not read), and those give back the same dataset."""
    _dataset(tmp_path / "d.mcap")
    data = read_dataset(tmp_path / "d.mcap")
    folder = export_lerobot(data, tmp_path / "lr")
    path = folder / culprit
    original = path.read_bytes()
    refused, offsets = 0, _flip_sample(path, 120)
    for offset in offsets:
        damaged = bytearray(original)
        damaged[offset] ^= 0x10
        path.write_bytes(bytes(damaged))
        try:
            back = import_lerobot(folder)
        except LeRobotFormatError as err:
            assert str(path) in str(err)
            refused += 1
        else:
            _assert_same(back, data)
    assert refused >= len(offsets) // 2  # most bytes are values, page headers and checksums
