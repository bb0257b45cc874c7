"""ROS bag reader on damaged bags: a damaged index or none falls back to the record
walker; bad input is an InputError naming the file."""

from __future__ import annotations

import shutil
import struct
from pathlib import Path

import pytest

pytest.importorskip("rosbags")

from rosbags.rosbag1 import Writer as Writer1  # noqa: E402

from lidarslam.errors import InputError  # noqa: E402
from lidarslam.io import bag_info, read_bag  # noqa: E402
from lidarslam.io import _ros1  # noqa: E402
from tiny_bags import check_info, check_scans, write_ros1, write_ros2  # noqa: E402


@pytest.fixture
def ros1_bag(tmp_path: Path) -> Path:
    return write_ros1(tmp_path / "tiny.bag")


def top_level_records(data: bytes):
    """``(offset, op, header fields)`` of the top-level records of an intact ROS1 bag."""
    out, off = [], len(_ros1.MAGIC)
    while off < len(data):
        (hlen,) = struct.unpack_from("<I", data, off)
        h = _ros1._fields(data[off + 4 : off + 4 + hlen])
        (dlen,) = struct.unpack_from("<I", data, off + 4 + hlen)
        out.append((off, h["op"][0], h, hlen))
        off += 8 + hlen + dlen
    return out


def test_wrong_index_length_falls_back_to_walker(ros1_bag: Path, tmp_path: Path):
    """The CCNY quirk: index-data records whose data length is not count * 12."""
    data = bytearray(ros1_bag.read_bytes())
    patched = 0
    for off, op, _h, hlen in top_level_records(bytes(data)):
        if op == _ros1.OP_INDEX_DATA:
            (dlen,) = struct.unpack_from("<I", data, off + 4 + hlen)
            struct.pack_into("<I", data, off + 4 + hlen, dlen + 2224)
            patched += 1
    assert patched >= 3
    bad = tmp_path / "bad_index.bag"
    bad.write_bytes(bytes(data))
    with pytest.raises(AssertionError):  # what rosbags does with it
        from rosbags.highlevel import AnyReader

        with AnyReader([bad]):
            pass
    info = bag_info(bad)
    assert info.reader == "ros1-walker"
    check_info(info, "ros1")
    check_scans(list(read_bag(bad)))


def test_unindexed_or_renamed_bag_uses_walker(ros1_bag: Path, tmp_path: Path):
    data = bytearray(ros1_bag.read_bytes())
    off, op, h, hlen = top_level_records(bytes(data))[0]
    assert op == _ros1.OP_BAG_HEADER
    at = data.index(b"index_pos=", off) + len(b"index_pos=")
    data[at : at + 8] = bytes(8)  # as a recording that was never closed
    unindexed = tmp_path / "unindexed.bag"
    unindexed.write_bytes(bytes(data))
    info = bag_info(unindexed)
    assert info.reader == "ros1-walker"
    check_info(info, "ros1")
    check_scans(list(read_bag(unindexed)))
    active = tmp_path / "tiny.bag.active"
    shutil.copy(ros1_bag, active)
    assert bag_info(active).reader == "ros1-walker"
    check_scans(list(read_bag(active)))


def test_bad_input_raises_input_error(tmp_path: Path, ros1_bag: Path):
    def fails(path: Path, pattern: str):
        with pytest.raises(InputError, match=pattern) as e:
            list(read_bag(path))
        assert e.value.path == str(path)
        assert str(e.value).startswith(f"{path}: ") and "\n" not in str(e.value)

    fails(tmp_path / "missing.bag", "no such file")
    (tmp_path / "notes.bag").write_text("hello\n")
    fails(tmp_path / "notes.bag", "not a ROS bag")
    (tmp_path / "empty.bag").write_bytes(b"")
    fails(tmp_path / "empty.bag", "empty file")
    (tmp_path / "random.db3").write_bytes(bytes(range(256)))
    fails(tmp_path / "random.db3", "not a ROS bag")
    (tmp_path / "folder").mkdir()
    fails(tmp_path / "folder", "no metadata.yaml")
    (tmp_path / "old.bag").write_bytes(b"#ROSBAG V1.2\n" + bytes(100))
    fails(tmp_path / "old.bag", "format 1.2 is not supported")
    sqlite_named_wrong = tmp_path / "bag.sqlite"
    sqlite_named_wrong.write_bytes(b"SQLite format 3\0" + bytes(100))
    fails(sqlite_named_wrong, r"must end in \.db3")
    (tmp_path / "junk.db3").write_bytes(b"SQLite format 3\0" + bytes(100))
    fails(tmp_path / "junk.db3", "bag")
    ros2 = write_ros2(tmp_path / "broken2")
    (ros2 / "metadata.yaml").write_text("rosbag2_bagfile_information: [\n")
    fails(ros2, "corrupt or unreadable")

    data = ros1_bag.read_bytes()
    truncated = tmp_path / "truncated.bag"
    truncated.write_bytes(data[: len(data) // 2])
    fails(truncated, "truncated|corrupt")
    # damage inside a chunk, past the index: bad message bytes or record headers
    for k, cut in enumerate((0.3, 0.5, 0.7)):
        bad = bytearray(data)
        at = int(len(data) * cut)
        bad[at : at + 40] = b"\xff" * 40
        p = tmp_path / f"damaged{k}.bag"
        p.write_bytes(bytes(bad))
        try:
            list(read_bag(p))
        except InputError as e:
            assert e.path == str(p)


def test_damaged_bz2_chunk(tmp_path: Path):
    p = write_ros1(tmp_path / "z.bag", compression=Writer1.CompressionFormat.BZ2)
    data = bytearray(p.read_bytes())
    chunk = next(r for r in top_level_records(bytes(data)) if r[1] == _ros1.OP_CHUNK)
    at = chunk[0] + 8 + chunk[3] + 20
    data[at : at + 16] = b"\x00" * 16
    p.write_bytes(bytes(data))
    with pytest.raises(InputError, match="z.bag"):
        list(read_bag(p))
