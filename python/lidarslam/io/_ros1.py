"""ROS1 bag files (format 2.0) on the wire: a small record walker and fast decoders.

:mod:`lidarslam.io.rosbag` reads bags with ``rosbags``; this module covers two gaps.

1. :class:`Ros1Walker` reads a ROS1 bag that ``rosbags`` cannot open, by walking
   its records in file order without using the index. The CCNY ``demo.bag`` is
   the case in point: the data length of both its index-data records is wrong
   (5560 instead of 278 x 12 = 3336, and 1640 instead of 82 x 12), so
   ``rosbags`` stops on ``assert size == count * 12``. The walker also reads a
   bag without an index (a recording that was never closed).
2. :func:`decode_laserscan` and :func:`decode_odometry` decode
   ``sensor_msgs/LaserScan`` and ``nav_msgs/Odometry`` straight from their ROS1
   serialization (``struct`` + ``numpy.frombuffer``), several times faster than
   a generic deserializer. Use them only for connections whose md5sum is the
   standard one (:data:`LASERSCAN_MD5`, :data:`ODOMETRY_MD5`): the md5sum fixes
   the wire layout.

Bag format 2.0 (http://wiki.ros.org/Bags/Format/2.0): the line ``#ROSBAG V2.0\\n``,
then records, each ``header_len u32, header, data_len u32, data`` (little endian).
A header is a run of fields ``field_len u32, b"name=value"``; its one-byte ``op``
field is the record type:

====  ============  ============================================================
op    record        used here
====  ============  ============================================================
0x03  bag header    skipped (data is padding)
0x05  chunk         header ``compression`` (none, bz2, lz4); data = records 0x07, 0x02
0x07  connection    header ``conn``, ``topic``; data = fields ``type``, ``md5sum``,
                    ``message_definition``
0x02  message data  header ``conn``, ``time`` (sec u32, nsec u32); data = the message
0x04  index data    skipped: ``count`` entries of 12 bytes (version 1). The walker
                    skips ``count * 12`` bytes, not ``data_len`` (the CCNY quirk)
0x06  chunk info    skipped
====  ============  ============================================================
"""

from __future__ import annotations

import bz2
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import numpy as np

MAGIC = b"#ROSBAG V2.0\n"
LASERSCAN_MD5 = "90c7ef2dc6895d81024acba2ac42f369"
ODOMETRY_MD5 = "cd5e73d190d741a2f92e81eda573aca7"

OP_MSG_DATA, OP_BAG_HEADER, OP_INDEX_DATA, OP_CHUNK, OP_CHUNK_INFO, OP_CONNECTION = (
    0x02, 0x03, 0x04, 0x05, 0x06, 0x07,
)

_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<3I")  # std_msgs/Header: seq, stamp.sec, stamp.nsec
# angle_min, angle_max, angle_increment, time_increment, scan_time, range_min, range_max
_SCAN_FIELDS = struct.Struct("<7f")
_POSE = struct.Struct("<7d")  # position x y z, orientation x y z w


class BagFormatError(ValueError):
    """The bytes are not a well-formed ROS1 bag or message."""


def normalize_msgtype(name: str) -> str:
    """``sensor_msgs/LaserScan`` -> ``sensor_msgs/msg/LaserScan`` (the rosbags spelling)."""
    pkg, _, typ = name.rpartition("/")
    if not pkg or pkg.endswith("/msg"):
        return name
    return f"{pkg}/msg/{typ}"


# ----------------------------------------------------------------------------- messages


def _string(buf: bytes | memoryview, off: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(buf, off)
    end = off + 4 + n
    if end > len(buf):
        raise BagFormatError("string runs past the end of the message")
    return bytes(buf[off + 4 : end]).decode("utf-8", errors="replace"), end


@dataclass
class LaserScanMsg:
    """The fields of a LaserScan that a 2D scan needs (``ranges`` as float64)."""

    seq: int
    sec: int
    nsec: int
    frame_id: str
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    ranges: np.ndarray


def decode_laserscan(buf: bytes | memoryview) -> LaserScanMsg:
    """Decode a ROS1-serialized ``sensor_msgs/LaserScan``.

    Layout: header (seq u32, stamp sec u32 + nsec u32, frame_id string), then
    angle_min, angle_max, angle_increment, time_increment, scan_time, range_min,
    range_max (float32 each), ranges float32[] and intensities float32[]
    (each array: a u32 length, then the values). Intensities are not read.
    """
    try:
        seq, sec, nsec = _STAMP.unpack_from(buf, 0)
        frame_id, off = _string(buf, 12)
        a_min, _a_max, a_inc, _t_inc, _scan_time, r_min, r_max = _SCAN_FIELDS.unpack_from(buf, off)
        off += _SCAN_FIELDS.size
        (n,) = _U32.unpack_from(buf, off)
        off += 4
        if off + 4 * n > len(buf):
            raise BagFormatError(f"LaserScan says {n} ranges but the message is too short")
        ranges = np.frombuffer(buf, dtype="<f4", count=n, offset=off).astype(np.float64)
    except struct.error as e:
        raise BagFormatError(f"LaserScan message is truncated ({e})") from None
    return LaserScanMsg(seq, sec, nsec, frame_id, a_min, a_inc, r_min, r_max, ranges)


@dataclass
class OdometryMsg:
    """Header, child frame and pose (position, orientation quaternion) of an Odometry."""

    sec: int
    nsec: int
    frame_id: str
    child_frame_id: str
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]  # x y z w


def decode_odometry(buf: bytes | memoryview) -> OdometryMsg:
    """Decode the header and pose of a ROS1-serialized ``nav_msgs/Odometry``.

    Layout: header (as LaserScan), child_frame_id string, pose.pose.position
    (3 float64), pose.pose.orientation (4 float64), then covariance and twist
    (not read).
    """
    try:
        _seq, sec, nsec = _STAMP.unpack_from(buf, 0)
        frame_id, off = _string(buf, 12)
        child, off = _string(buf, off)
        px, py, pz, qx, qy, qz, qw = _POSE.unpack_from(buf, off)
    except struct.error as e:
        raise BagFormatError(f"Odometry message is truncated ({e})") from None
    return OdometryMsg(sec, nsec, frame_id, child, (px, py, pz), (qx, qy, qz, qw))


# ----------------------------------------------------------------------------- records


@dataclass
class Ros1Connection:
    conn: int
    topic: str
    msgtype: str  # normalized, e.g. sensor_msgs/msg/LaserScan
    md5sum: str
    msgdef: str


def _fields(raw: bytes) -> dict[str, bytes]:
    """Parse a record header (or connection data): ``len u32, name=value`` repeated."""
    out: dict[str, bytes] = {}
    off = 0
    while off < len(raw):
        if off + 4 > len(raw):
            raise BagFormatError("record header is truncated")
        (n,) = _U32.unpack_from(raw, off)
        field = raw[off + 4 : off + 4 + n]
        if len(field) != n or b"=" not in field:
            raise BagFormatError("malformed record header field")
        name, _, value = field.partition(b"=")
        out[name.decode("ascii", errors="replace")] = value
        off += 4 + n
    return out


def _u32_field(h: dict[str, bytes], name: str) -> int:
    v = h.get(name)
    if v is None or len(v) != 4:
        raise BagFormatError(f"record header has no 4-byte {name!r} field")
    return _U32.unpack(v)[0]


def _read_exact(f: BinaryIO, n: int, what: str) -> bytes:
    b = f.read(n)
    if len(b) != n:
        raise BagFormatError(f"file ends inside a {what} (truncated bag)")
    return b


def _records(f: BinaryIO) -> Iterator[tuple[dict[str, bytes], bytes | None]]:
    """Top-level records as ``(header, data)``; ``data`` is None for skipped records."""
    while True:
        head = f.read(4)
        if not head:
            return
        if len(head) != 4:
            raise BagFormatError("file ends inside a record (truncated bag)")
        (hlen,) = _U32.unpack(head)
        h = _fields(_read_exact(f, hlen, "record header"))
        (dlen,) = _U32.unpack(_read_exact(f, 4, "record"))
        op = h.get("op", b"\0")[0]
        if op == OP_INDEX_DATA and _u32_field(h, "ver") == 1:
            dlen = 12 * _u32_field(h, "count")  # trust the count, not data_len (CCNY quirk)
        if op in (OP_CHUNK, OP_CONNECTION, OP_MSG_DATA):
            yield h, _read_exact(f, dlen, "record")
        else:
            f.seek(dlen, 1)
            yield h, None


def _inner_records(data: bytes) -> Iterator[tuple[dict[str, bytes], memoryview]]:
    """The records inside a decompressed chunk."""
    view = memoryview(data)
    off = 0
    while off < len(data):
        if off + 4 > len(data):
            raise BagFormatError("chunk ends inside a record")
        (hlen,) = _U32.unpack_from(data, off)
        h = _fields(data[off + 4 : off + 4 + hlen])
        off += 4 + hlen
        if off + 4 > len(data):
            raise BagFormatError("chunk ends inside a record")
        (dlen,) = _U32.unpack_from(data, off)
        off += 4
        if off + dlen > len(data):
            raise BagFormatError("chunk ends inside a record")
        yield h, view[off : off + dlen]
        off += dlen


def _decompress(h: dict[str, bytes], data: bytes) -> bytes:
    kind = h.get("compression", b"none").decode("ascii", errors="replace")
    try:
        if kind == "none":
            return data
        if kind == "bz2":
            return bz2.decompress(data)
        if kind == "lz4":
            import lz4.frame  # a dependency of rosbags

            return lz4.frame.decompress(data)
    except (OSError, ValueError, RuntimeError) as e:
        raise BagFormatError(f"cannot decompress a {kind} chunk: {e}") from None
    raise BagFormatError(f"unsupported chunk compression {kind!r}")


class Ros1Walker:
    """Messages of a ROS1 bag (format 2.0) in file order, read record by record.

    Holds one decompressed chunk in memory at a time. ``connections`` fills in as
    connection records are met (each chunk repeats the ones its messages use).
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.connections: dict[int, Ros1Connection] = {}

    def _connection(self, h: dict[str, bytes], data: bytes | memoryview) -> None:
        conn = _u32_field(h, "conn")
        if conn in self.connections:
            return
        d = _fields(bytes(data))
        if "type" not in d:
            raise BagFormatError("connection record has no message type")
        self.connections[conn] = Ros1Connection(
            conn=conn,
            topic=h.get("topic", b"").decode("utf-8", errors="replace"),
            msgtype=normalize_msgtype(d["type"].decode("utf-8", errors="replace")),
            md5sum=d.get("md5sum", b"").decode("ascii", errors="replace"),
            msgdef=d.get("message_definition", b"").decode("utf-8", errors="replace"),
        )

    def _message(self, h: dict[str, bytes], data: bytes | memoryview):
        conn = self.connections.get(_u32_field(h, "conn"))
        if conn is None:
            raise BagFormatError("message record refers to an unknown connection")
        t = h.get("time", b"")
        if len(t) != 8:
            raise BagFormatError("message record has no 8-byte time field")
        sec, nsec = struct.unpack("<2I", t)
        return conn, sec * 1_000_000_000 + nsec, data

    def messages(self) -> Iterator[tuple[Ros1Connection, int, memoryview | bytes]]:
        """Yield ``(connection, bag time in ns, serialized message)`` for every message."""
        with open(self.path, "rb") as f:
            if f.read(len(MAGIC)) != MAGIC:
                raise BagFormatError("not a ROS1 bag (format 2.0): bad first line")
            for h, data in _records(f):
                if data is None:
                    continue
                op = h.get("op", b"\0")[0]
                if op == OP_CONNECTION:
                    self._connection(h, data)
                elif op == OP_MSG_DATA:
                    yield self._message(h, data)
                elif op == OP_CHUNK:
                    for ih, idata in _inner_records(_decompress(h, data)):
                        iop = ih.get("op", b"\0")[0]
                        if iop == OP_CONNECTION:
                            self._connection(ih, idata)
                        elif iop == OP_MSG_DATA:
                            yield self._message(ih, idata)
