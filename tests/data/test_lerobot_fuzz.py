"""A fuzz layer over `pst import lerobot` of pst's own exports, driven by hypothesis: one of the
export's parquet files (the data, the episodes metadata, the tasks) with one to four bytes
flipped, cut short, or followed by garbage either imports exactly as the intact export does (a
change in bytes the import never reads, such as page statistics) or is refused with one
LeRobotFormatError naming that file. Never another exception, never different numbers: the page
checksums that export writes catch a change in any page.

The default suite runs a bounded, derandomized number of examples (a few seconds); the `slow`
marker runs many more, randomly (`pytest -m slow tests/data/test_lerobot_fuzz.py`).
"""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st
from pst.data.dataset import read_dataset
from pst.data.lerobot import LeRobotFormatError, export_lerobot, import_lerobot

from tests.data.test_lerobot import _assert_same
from tests.data.test_lerobot_refusals import _dataset
from tests.fuzzing import DAMAGE, damaged, fuzz_settings

FAST, SLOW = fuzz_settings(200)
FILES = ("data/chunk-000/file-000.parquet", "meta/episodes/chunk-000/file-000.parquet", "meta/tasks.parquet")


class _Export:
    """A pst export, the dataset it came from, and each parquet file's intact bytes; its repr
    is short, for hypothesis' reports."""

    def __init__(self, folder):
        _dataset(folder / "d.mcap", lengths=(5, 1, 4))
        self.data = read_dataset(folder / "d.mcap")
        self.folder = export_lerobot(self.data, folder / "lr")
        self.intact = {name: (self.folder / name).read_bytes() for name in FILES}

    def __repr__(self) -> str:
        return "export"


@pytest.fixture(scope="module")
def export(tmp_path_factory) -> _Export:
    return _Export(tmp_path_factory.mktemp("lerobot"))


def _example(export: _Export, name: str, damage) -> None:
    path = export.folder / name
    path.write_bytes(damaged(export.intact[name], damage))
    try:
        got = import_lerobot(export.folder)
    except LeRobotFormatError as err:
        assert str(err).startswith(str(path)), err
    else:
        _assert_same(got, export.data)
    finally:
        path.write_bytes(export.intact[name])


@FAST
@given(name=st.sampled_from(FILES), damage=DAMAGE)
def test_a_damaged_export_imports_exactly_or_is_refused_naming_the_file(export, name, damage):
    _example(export, name, damage)


@pytest.mark.slow
@SLOW
@given(name=st.sampled_from(FILES), damage=DAMAGE)
def test_a_damaged_export_imports_exactly_or_is_refused_naming_the_file_many(export, name, damage):
    _example(export, name, damage)
