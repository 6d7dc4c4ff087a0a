"""A fuzz layer over `pst import rosbag`, driven by hypothesis: a small bag with one to four
bytes flipped, cut short, or followed by garbage either imports exactly as the intact bag does
(a change the import never reads, or a CRC field zeroed so that it is not checked) or is refused
with one ValueError naming the file. Never another exception, never different numbers.

The default suite runs a bounded, derandomized number of examples (a few seconds); the `slow`
marker runs many more, randomly (`pytest -m slow tests/data/test_rosbag_fuzz.py`).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from pst.data.rosbag import import_rosbag

from tests.data.test_rosbag import SPEC, write_bag
from tests.data.test_rosbag_damaged import _records, _with_data_crc
from tests.fuzzing import DAMAGE, damaged, fuzz_settings

FAST, SLOW = fuzz_settings(300)


class _Bags:
    """The same bag without and with its data-section CRC (`variants[with_data_crc]`: bytes and
    episodes), and a folder to write damaged copies in; its repr is short, for hypothesis' reports."""

    def __init__(self, folder):
        write_bag(folder / "plain.mcap", spans=((0.0, 0.4), (1.5, 1.9)))
        plain = (folder / "plain.mcap").read_bytes()
        episodes = import_rosbag(folder / "plain.mcap", SPEC).episodes
        self.folder, self.variants = folder, [(plain, episodes), (_with_data_crc(plain), episodes)]

    def __repr__(self) -> str:
        return "bags"


@pytest.fixture(scope="module")
def bags(tmp_path_factory) -> _Bags:
    return _Bags(tmp_path_factory.mktemp("bags"))


def _check(folder, bag: bytes, want, data: bytes) -> None:
    path = folder / "damaged.mcap"
    path.write_bytes(data)
    try:
        got = import_rosbag(path, SPEC).episodes
    except ValueError as err:
        assert str(err).startswith(f"BAG: {path} is "), err
        return
    assert len(got) == len(want)
    for a, b in zip(got, want):
        for field in ("ee", "entities", "targets", "extras"):
            assert np.array_equal(getattr(a.obs, field), getattr(b.obs, field)), field
        assert np.array_equal(a.actions, b.actions) and a.meta["start_ns"] == b.meta["start_ns"]


def _example(bags, with_data_crc: bool, damage) -> None:
    bag, want = bags.variants[with_data_crc]
    _check(bags.folder, bag, want, damaged(bag, damage))


@FAST
@given(with_data_crc=st.booleans(), damage=DAMAGE)
def test_a_damaged_bag_is_refused_by_name_or_imports_unchanged(bags, with_data_crc, damage):
    _example(bags, with_data_crc, damage)


@pytest.mark.slow
@SLOW
@given(with_data_crc=st.booleans(), damage=DAMAGE)
def test_a_damaged_bag_is_refused_by_name_or_imports_unchanged_many(bags, with_data_crc, damage):
    _example(bags, with_data_crc, damage)


def test_the_fuzzed_bag_has_every_kind_of_record(bags):
    # The property is only as strong as the bag: chunks, indexes, a summary, a footer.
    opcodes = {opcode for _, opcode, _ in _records(bags.variants[0][0])}
    assert {0x01, 0x06, 0x07, 0x0F, 0x03, 0x04, 0x08, 0x0B, 0x0E, 0x02} <= opcodes
