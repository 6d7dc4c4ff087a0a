"""`pst import rosbag` checks every CRC an MCAP bag carries (each chunk's, the data section's, the
summary's, each attachment's) and its framing before decoding anything. One byte flipped in a
zstd chunk imported with exit status 0 and a cube x of 1.53e52; an empty or truncated bag gave
"unexpected EndOfFile" (exit 1). Now a damaged bag is one ValueError naming the file (exit 2 on
the command line), and nothing is written."""

from __future__ import annotations

import struct
import zlib

import numpy as np
import pytest
from pst.cli import main
from pst.data.rosbag import import_rosbag

from tests.data.test_rosbag import SPEC, write_bag


def _records(data: bytes) -> list[tuple[int, int, int]]:
    """`(start, opcode, length)` of each top-level record of an MCAP file's bytes."""
    out, pos = [], 8
    while pos < len(data) - 8:
        opcode, length = struct.unpack_from("<BQ", data, pos)
        out.append((pos, opcode, length))
        pos += 9 + length
    return out


@pytest.fixture(scope="module")
def plain_bag(tmp_path_factory) -> bytes:
    """A bag as mcap's Python writer makes it: chunk and summary CRCs, no data-section CRC."""
    path = tmp_path_factory.mktemp("bag") / "bag.mcap"
    write_bag(path, spans=((0.0, 0.5),))
    return path.read_bytes()


def _with_data_crc(data: bytes) -> bytes:
    """The bag `data` with its data-section CRC filled in, as writers that compute it leave it."""
    ((data_end, _, _),) = [r for r in _records(data) if r[1] == 0x0F]
    crc = struct.pack("<I", zlib.crc32(data[:data_end]))
    return data[: data_end + 9] + crc + data[data_end + 13 :]


@pytest.fixture(scope="module")
def bag(plain_bag) -> bytes:
    return _with_data_crc(plain_bag)


def test_the_data_sections_crc_is_checked(tmp_path, bag):
    path = tmp_path / "bag.mcap"
    path.write_bytes(bag)
    import_rosbag(path, SPEC)
    # A byte of the header's library name: covered by no CRC but the data section's.
    path.write_bytes(_flipped(bag, 43))
    with pytest.raises(ValueError, match=f"BAG: {path} is damaged: its data section's CRC"):
        import_rosbag(path, SPEC)


def _flipped(data: bytes, at: int, mask: int = 0x10) -> bytes:
    return data[:at] + bytes([data[at] ^ mask]) + data[at + 1 :]


def test_a_flipped_byte_in_a_zstd_chunk_is_refused_naming_the_bag(tmp_path, bag):
    ((start, _, length),) = [r for r in _records(bag) if r[1] == 0x06]
    # The chunk's compressed records follow its 44 bytes of times, size, CRC and compression name.
    compressed = range(start + 9 + 44, start + 9 + length)
    path = tmp_path / "bag.mcap"
    for at in compressed[:: len(compressed) // 40]:
        path.write_bytes(_flipped(bag, at))
        with pytest.raises(ValueError, match=f"BAG: {path} is damaged"):
            import_rosbag(path, SPEC)


def test_a_flip_in_any_record_is_refused_naming_the_bag(tmp_path, bag):
    path = tmp_path / "bag.mcap"
    for start, _, length in _records(bag):
        # A byte of the record's body, and one of its length.
        for at in (start + 9 + length // 2, start + 1):
            path.write_bytes(_flipped(bag, at))
            with pytest.raises(ValueError, match=f"BAG: {path} is "):
                import_rosbag(path, SPEC)


def test_without_a_data_crc_a_flip_is_refused_or_changes_nothing(tmp_path, plain_bag):
    # The records no other CRC covers (the header, message indexes) are never read for data.
    path = tmp_path / "bag.mcap"
    path.write_bytes(plain_bag)
    want = import_rosbag(path, SPEC).episodes
    for start, _, length in _records(plain_bag):
        for at in (start + 9 + length // 2, start + 1):
            path.write_bytes(_flipped(plain_bag, at))
            try:
                got = import_rosbag(path, SPEC).episodes
            except ValueError as err:
                assert f"BAG: {path} is " in str(err)
                continue
            assert len(got) == len(want)
            for a, b in zip(got, want):
                assert np.array_equal(a.obs.ee, b.obs.ee) and np.array_equal(a.obs.entities, b.obs.entities)
                assert np.array_equal(a.actions, b.actions)


def test_the_closing_magic_and_the_header_are_checked(tmp_path, bag):
    path = tmp_path / "bag.mcap"
    for at in (len(bag) - 1, 3, 12):
        path.write_bytes(_flipped(bag, at))
        with pytest.raises(ValueError, match=f"BAG: {path} is "):
            import_rosbag(path, SPEC)


@pytest.mark.parametrize("keep", [0, 1, 8, 9, 60, 0.5, -9, -8, -1])
def test_an_empty_or_truncated_bag_is_one_line_naming_it_with_status_2(tmp_path, capsys, bag, keep):
    n = int(len(bag) * keep) if isinstance(keep, float) else keep % len(bag) if keep < 0 else keep
    path = tmp_path / "bag.mcap"
    path.write_bytes(bag[:n])
    argv = ["import", "rosbag", str(path), "--ee", "/ee_pose", "--rate", "10", "--out", str(tmp_path / "d.mcap")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"pst: error: BAG: {path} is ") and len(err.strip().splitlines()) == 1, err
    what = err.split(f"{path} is ", 1)[1]
    assert "EndOfFile" not in what
    assert what.startswith("empty") if n == 0 else "truncated" in what
    assert not (tmp_path / "d.mcap").exists()


def test_a_rosbag2_sqlite_bag_is_refused_with_the_conversion_to_use(tmp_path):
    path = tmp_path / "bag_0.db3"
    path.write_bytes(b"SQLite format 3\x00" + bytes(100))
    with pytest.raises(ValueError, match="not an MCAP file .*ros2 bag convert"):
        import_rosbag(path, SPEC)
