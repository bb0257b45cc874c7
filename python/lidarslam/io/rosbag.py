"""ROS bags: laser scans, odometry and the laser mounting offset, without ROS.

Reads ROS1 ``.bag`` files and ROS2 bags (a folder with ``metadata.yaml``, or a
bare ``.db3`` / ``.mcap`` file) with the pure-Python ``rosbags`` package
(``pip install 'lidarslam[bags]'``). Message types are registered from the bag's
own message definitions, so types that rosbags' built-in ROS1 store lacks (such as
``tf2_msgs/TFMessage`` in the Intel and Freiburg bags) are understood.

- Scans come from the ``sensor_msgs/msg/LaserScan`` topic, found by type
  (``topic=`` picks one when there are several). Each message becomes one
  :class:`~lidarslam.types.Scan` with its own ``angle_min`` and
  ``angle_increment``: the layout can change between messages (the Freiburg
  hospital bag mixes 181 beams from -90 deg with 180 beams from -89.75 deg);
  ``angle_convention="carmen"`` gives 180/360-beam scans CARMEN's 1/0.5 deg steps
  instead, for bags converted from CARMEN logs (see :func:`read_bag`).
  ``Scan.timestamp`` is ``header.stamp``. A reading at or beyond ``range_max`` is
  no return (:meth:`Scan.valid` drops it).
- Order: scans come in the order the sensor produced them. Bags are stored in
  time order, and a recorder that stamped messages out of acquisition order
  shuffles them: the Intel bag's stamps (the log's bursty IPC times) put 674 scans
  up to 14 places from where ``header.seq`` says they were taken, and tracking them
  in stamp order sends the robot back and forth. ROS1 scans are therefore put back
  in ``header.seq`` order through a bounded buffer (:data:`REORDER_WINDOW` scans;
  streaming is kept). Timestamps are not changed, so they need not increase.
- Odometry: with a ``nav_msgs/msg/Odometry`` topic, each scan gets the pose
  ``(x, y, yaw)`` of the latest odometry message stamped at or before it (the
  robot base in the odometry frame; None if there is none yet). The SLAM ignores
  it unless asked to use it.
- Laser offset: the pose ``(x, y, yaw)`` of the scan's ``header.frame_id`` in the
  robot's base frame, composed from the ``/tf_static`` transforms (a chain such as
  base_footprint -> base_link -> laser is followed through). The base frame is the
  odometry's ``child_frame_id``, else ``base_link`` or ``base_footprint``, else
  the root of the laser's transform tree. The reader does not apply it to the scans.

Messages are streamed: :func:`read_bag` returns a :class:`BagScans`, whose
``len()`` comes from the bag's index and whose iteration reads the bag (one chunk
in memory at a time for ROS1). ROS1 LaserScan and Odometry messages with the
standard md5sum are decoded with numpy directly (:mod:`lidarslam.io._ros1`),
giving the same values as rosbags' deserializer several times faster. A ROS1 bag that
rosbags cannot open (a damaged index like the CCNY demo bag's, or none) is read
by the small record walker in :mod:`lidarslam.io._ros1` (``BagInfo.reader`` says
which reader was used). Every failure on the user's data raises
:class:`~lidarslam.errors.InputError` naming the file.
"""

from __future__ import annotations

import bisect
import heapq
import math
from collections import Counter, defaultdict, deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from lidarslam.errors import InputError
from lidarslam.io._files import PathLike
from lidarslam.io.carmen import CARMEN_INCREMENTS
from lidarslam.io._ros1 import (
    LASERSCAN_MD5,
    MAGIC,
    ODOMETRY_MD5,
    BagFormatError,
    Ros1Walker,
    decode_laserscan,
    decode_odometry,
)
from lidarslam.types import Scan

SCAN_TYPE = "sensor_msgs/msg/LaserScan"
ODOMETRY_TYPE = "nav_msgs/msg/Odometry"
TF_TYPE = "tf2_msgs/msg/TFMessage"
TF_STATIC_TOPIC = "/tf_static"
BASE_FRAMES = ("base_link", "base_footprint")
REORDER_WINDOW = 64  # scans: the farthest a scan may sit from its sequence position and be put back
MAX_PENDING = 1000  # scans held back at most while waiting for the odometry that follows them
BAG_ANGLE_CONVENTIONS = ("message", "carmen")

_SQLITE_MAGIC = b"SQLite format 3\0"
_MCAP_MAGIC = b"\x89MCAP0\r\n"

Pose2 = tuple[float, float, float]


class Topic(NamedTuple):
    msgtype: str | None  # None when the topic's connections disagree on the type
    count: int


@dataclass(frozen=True)
class BagInfo:
    """What a bag holds, read from its index plus a few messages.

    ``laser_offset`` is the laser's pose in ``base_frame`` (metres, radians), None
    without ``/tf_static`` or when it does not connect the laser frame to a base.
    ``first_stamp`` / ``last_stamp`` are the header stamps of the first and last
    scan (in bag order). ``reader`` is ``"rosbags"`` or ``"ros1-walker"``.
    ``first_layout`` is the first scan's ``(beams, angle_min, angle_increment)``.
    """

    path: str
    format: str  # "ros1" or "ros2"
    reader: str
    topics: dict[str, Topic]
    scan_topic: str
    scan_count: int
    laser_frame: str | None
    base_frame: str | None
    laser_offset: Pose2 | None
    odometry_topic: str | None
    first_stamp: float | None
    last_stamp: float | None
    first_layout: tuple[int, float, float] | None = None

    @property
    def spread_like_a_converted_carmen_log(self) -> bool:
        """The first scan has 180 or 360 beams spread over exactly 180 degrees: the
        layout a converter gives CARMEN FLASER lines, whose laser stepped 1 or 0.5
        degrees (``read_bag(..., angle_convention="carmen")``)."""
        if self.first_layout is None:
            return False
        n, _, inc = self.first_layout
        return n in (180, 360) and abs(inc - math.pi / (n - 1)) <= 1e-6 * inc

    @property
    def duration(self) -> float:
        if self.first_stamp is None or self.last_stamp is None:
            return 0.0
        return self.last_stamp - self.first_stamp


class BagScans:
    """The scans of one bag topic: ``len()`` from the index, iteration streams the bag.

    Each iteration reads the bag afresh; ``info`` is the :class:`BagInfo`;
    ``angle_convention`` is as :func:`read_bag` takes it.
    """

    def __init__(self, info: BagInfo, angle_convention: str = "message"):
        _check_angle_convention(angle_convention)
        self.info = info
        self.angle_convention = angle_convention

    def __len__(self) -> int:
        return self.info.scan_count

    def __iter__(self) -> Iterator[Scan]:
        info = self.info
        backend = _open(Path(info.path), walker=info.reader == _WalkerBackend.name)
        try:
            scans = _stream(backend, info)
            yield from (_carmen_angles(s) for s in scans) if self.angle_convention == "carmen" else scans
        except InputError:
            raise
        except Exception as e:
            raise _data_error(info.path, e) from e
        finally:
            backend.close()

    def __repr__(self) -> str:
        return f"BagScans({self.info.path!r}, topic={self.info.scan_topic!r}, scans={len(self)})"


def _check_angle_convention(angle_convention: str) -> None:
    if angle_convention not in BAG_ANGLE_CONVENTIONS:
        raise ValueError(
            f"angle convention must be one of {', '.join(BAG_ANGLE_CONVENTIONS)}, got {angle_convention!r}"
        )


def _carmen_angles(scan: Scan) -> Scan:
    """``scan`` with CARMEN's beam spacing for its beam count (``angle_min`` kept)."""
    increment = CARMEN_INCREMENTS.get(len(scan.ranges))
    if increment is None or increment == scan.angle_increment:
        return scan
    return replace(scan, angle_increment=increment)


def read_bag(
    path: PathLike,
    *,
    topic: str | None = None,
    odometry_topic: str | None = None,
    odometry: bool = True,
    angle_convention: str = "message",
) -> BagScans:
    """The laser scans of a ROS1 or ROS2 bag (see the module docstring).

    ``topic`` selects the LaserScan topic (required when the bag has several);
    ``odometry_topic`` the Odometry topic (default: the only one, or ``/odom``).
    ``odometry=False`` skips odometry (``Scan.odometry`` stays None; faster).
    ``angle_convention``: ``"message"`` (default) takes each LaserScan's
    ``angle_increment``; ``"carmen"`` gives scans of 180/181 beams 1 deg steps and
    of 360/361 beams 0.5 deg steps from the message's ``angle_min``, and leaves
    other beam counts as the message has them (as the CARMEN
    reader does for FLASER lines, :func:`~lidarslam.io.carmen.flaser_angles`), for
    bags converted from CARMEN logs whose converter spread n beams over pi/(n-1)
    (the Intel and Freiburg 079 bags: BENCHMARKS.md measures the difference).
    The bag, the topics and the first scan are checked at once (InputError);
    damage met later raises InputError during the iteration.
    """
    _check_angle_convention(angle_convention)
    info = bag_info(path, topic, odometry_topic=odometry_topic)
    if info.scan_count == 0:
        raise InputError(f"topic {info.scan_topic} has no messages", path)
    if not odometry:
        info = replace(info, odometry_topic=None)
    return BagScans(info, angle_convention)


def bag_info(
    path: PathLike, topic: str | None = None, *, odometry_topic: str | None = None
) -> BagInfo:
    """Topics, scan count, laser frame and offset, first/last scan stamp of a bag.

    Reads the index plus the first and last scan, the first odometry message and
    ``/tf_static``, not every message (except for bags the ROS1 record walker reads).
    """
    p = Path(path)
    backend = _open(p)
    try:
        return _gather_info(backend, p, topic, odometry_topic)
    except InputError:
        raise
    except Exception as e:
        raise _data_error(p, e) from e
    finally:
        backend.close()


# ----------------------------------------------------------------------------- opening


def _describe(e: BaseException) -> str:
    """One line: the exception type and its message, whitespace collapsed, capped."""
    text = " ".join(str(e).split())
    if len(text) > 300:
        text = text[:297] + "..."
    return f"{type(e).__name__}: {text}" if text else type(e).__name__


def _data_error(path: PathLike, e: BaseException) -> InputError:
    if isinstance(e, BagFormatError):
        return InputError(f"corrupt bag: {e}", path)
    return InputError(f"corrupt or unreadable bag ({_describe(e)})", path)


def _sniff(path: Path) -> tuple[str, Path]:
    """``("ros1" | "ros2", path to open)``; InputError if ``path`` is no bag."""
    if not path.exists():
        raise InputError("no such file or folder", path)
    if path.is_dir():
        if not (path / "metadata.yaml").is_file():
            raise InputError("is a folder but not a ROS2 bag (it has no metadata.yaml)", path)
        return "ros2", path
    if path.name == "metadata.yaml":
        return "ros2", path.parent
    try:
        with open(path, "rb") as f:
            head = f.read(16)
    except OSError as e:
        raise InputError(f"cannot open: {e.strerror or e}", path) from e
    if head.startswith(MAGIC):
        return "ros1", path
    if head.startswith(b"#ROSBAG V"):
        version = head[len(b"#ROSBAG V") :].split(b"\n")[0].decode("ascii", errors="replace")
        raise InputError(f"ROS1 bag format {version} is not supported (only 2.0)", path)
    for magic, suffix in ((_SQLITE_MAGIC, ".db3"), (_MCAP_MAGIC, ".mcap")):
        if head.startswith(magic):
            if path.suffix != suffix:
                raise InputError(
                    f"looks like a ROS2 {suffix} file; its name must end in {suffix}", path
                )
            return "ros2", path
    if not head:
        raise InputError("empty file, not a ROS bag", path)
    raise InputError(
        "not a ROS bag (expected a ROS1 .bag file, a ROS2 bag folder or a .db3/.mcap file)", path
    )


def _require_rosbags(path: Path) -> None:
    try:
        import rosbags  # noqa: F401
    except ImportError:
        raise InputError(
            "reading ROS bags needs the `rosbags` package: pip install 'lidarslam[bags]'", path
        ) from None


def _open(path: Path, *, walker: bool = False) -> _RosbagsBackend | _WalkerBackend:
    """Open a bag with rosbags, or a ROS1 bag that rosbags refuses with the walker."""
    kind, target = _sniff(path)
    _require_rosbags(path)
    rosbags_error: Exception | None = None
    if not walker and (kind == "ros2" or target.suffix == ".bag"):
        try:
            return _RosbagsBackend(target, ros2=kind == "ros2")
        except Exception as e:  # rosbags raises many kinds, including AssertionError
            if kind == "ros2":
                raise _data_error(path, e) from e
            rosbags_error = e
    try:
        return _WalkerBackend(target)
    except Exception as e:
        err = _data_error(path, e)
        if rosbags_error is not None:
            err = InputError(f"{err.reason}; rosbags: {_describe(rosbags_error)}", path)
        raise err from e


class _RosbagsBackend:
    """A bag opened with ``rosbags.highlevel.AnyReader``."""

    name = "rosbags"

    def __init__(self, path: Path, *, ros2: bool):
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        self.ros2 = ros2
        # A ROS2 bag may carry no message definitions; then standard types apply.
        default = get_typestore(Stores.LATEST) if ros2 else None
        self._reader = AnyReader([path], default_typestore=default)
        self._reader.open()
        self._conns: dict[str, list[Any]] = defaultdict(list)
        for c in self._reader.connections:
            self._conns[c.topic].append(c)
        self.topics = {
            name: Topic(info.msgtype, int(info.msgcount))
            for name, info in self._reader.topics.items()
        }

    def md5(self, topic: str) -> str | None:
        digests = {c.digest for c in self._conns[topic]}
        return digests.pop() if len(digests) == 1 and not self.ros2 else None

    def messages(self, topics: set[str], start: int | None = None) -> Iterator[tuple[str, Any]]:
        conns = [c for t in topics for c in self._conns.get(t, [])]
        if not conns:
            return
        for c, _t, raw in self._reader.messages(conns, start=start):
            yield c.topic, raw

    def deserialize(self, topic: str, raw: Any) -> Any:
        return self._reader.deserialize(raw, self.topics[topic].msgtype)

    def first(self, topic: str) -> Any | None:
        gen = self.messages({topic})
        try:
            item = next(gen, None)
        finally:
            gen.close()
        return None if item is None else item[1]

    def last(self, topic: str) -> Any | None:
        """The last message, from a window at the end of the bag that grows until it has one."""
        begin, end = self._reader.start_time, self._reader.end_time
        window = 1_000_000_000
        while True:
            start = max(begin, end - window)
            last = None
            for _t, raw in self.messages({topic}, start=start):
                last = raw
            if last is not None or start <= begin:
                return last
            window *= 16

    def close(self) -> None:
        self._reader.close()


class _WalkerBackend:
    """A ROS1 bag read record by record (:class:`lidarslam.io._ros1.Ros1Walker`).

    Opening walks the whole file once to count the messages per topic (the walker
    does not trust the index).
    """

    name = "ros1-walker"
    ros2 = False

    def __init__(self, path: Path):
        self._walker = Ros1Walker(path)
        counts: Counter[str] = Counter()
        self._first: dict[str, bytes] = {}
        last: dict[str, Any] = {}
        for c, _t, raw in self._walker.messages():
            counts[c.topic] += 1
            if c.topic not in self._first:
                self._first[c.topic] = bytes(raw)
            last[c.topic] = raw
        self._last = {k: bytes(v) for k, v in last.items()}
        self._conns: dict[str, list[Any]] = defaultdict(list)
        for c in self._walker.connections.values():
            self._conns[c.topic].append(c)
        self.topics = {}
        for name, conns in sorted(self._conns.items()):
            types = {c.msgtype for c in conns}
            self.topics[name] = Topic(types.pop() if len(types) == 1 else None, counts[name])
        self._typestore: Any = None
        self._registered: set[str] = set()

    def md5(self, topic: str) -> str | None:
        digests = {c.md5sum for c in self._conns[topic]}
        return digests.pop() if len(digests) == 1 else None

    def messages(self, topics: set[str]) -> Iterator[tuple[str, Any]]:
        for c, _t, raw in self._walker.messages():
            if c.topic in topics:
                yield c.topic, raw

    def deserialize(self, topic: str, raw: Any) -> Any:
        """Deserialize with a type store built from the bag's own definitions."""
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore

        if self._typestore is None:
            self._typestore = get_typestore(Stores.EMPTY)
        conn = self._conns[topic][0]
        if conn.msgtype not in self._registered:
            self._typestore.register(get_types_from_msg(conn.msgdef, conn.msgtype))
            self._registered.add(conn.msgtype)
        return self._typestore.deserialize_ros1(raw, conn.msgtype)

    def first(self, topic: str) -> bytes | None:
        return self._first.get(topic)

    def last(self, topic: str) -> bytes | None:
        return self._last.get(topic)

    def close(self) -> None:
        pass


# ----------------------------------------------------------------------------- decoding

_Backend = _RosbagsBackend | _WalkerBackend


def _scan_decoder(b: _Backend, topic: str) -> Callable[[Any], tuple[int, str, Scan]]:
    """``raw -> (stamp in ns, frame_id, Scan)``: numpy for standard ROS1 LaserScans."""
    if not b.ros2 and b.md5(topic) == LASERSCAN_MD5:

        def fast(raw: Any) -> tuple[int, str, Scan]:
            m = decode_laserscan(raw)
            scan = Scan(
                timestamp=m.sec + m.nsec * 1e-9,
                ranges=m.ranges,
                angle_min=m.angle_min,
                angle_increment=m.angle_increment,
                range_min=m.range_min,
                range_max=m.range_max,
                seq=m.seq,
            )
            return m.sec * 1_000_000_000 + m.nsec, m.frame_id, scan

        return fast

    def generic(raw: Any) -> tuple[int, str, Scan]:
        m = b.deserialize(topic, raw)
        st = m.header.stamp
        scan = Scan(
            timestamp=st.sec + st.nanosec * 1e-9,
            ranges=np.asarray(m.ranges, dtype=np.float64),
            angle_min=float(m.angle_min),
            angle_increment=float(m.angle_increment),
            range_min=float(m.range_min),
            range_max=float(m.range_max),
            seq=getattr(m.header, "seq", None),  # ROS2 headers have none
        )
        return st.sec * 1_000_000_000 + st.nanosec, m.header.frame_id, scan

    return generic


def _yaw(qx: float, qy: float, qz: float, qw: float) -> float:
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def _odometry_decoder(b: _Backend, topic: str) -> Callable[[Any], tuple[int, str, Pose2]]:
    """``raw -> (stamp in ns, child_frame_id, (x, y, yaw))``."""
    if not b.ros2 and b.md5(topic) == ODOMETRY_MD5:

        def fast(raw: Any) -> tuple[int, str, Pose2]:
            m = decode_odometry(raw)
            pose = (m.position[0], m.position[1], _yaw(*m.orientation))
            return m.sec * 1_000_000_000 + m.nsec, m.child_frame_id, pose

        return fast

    def generic(raw: Any) -> tuple[int, str, Pose2]:
        m = b.deserialize(topic, raw)
        st, p, q = m.header.stamp, m.pose.pose.position, m.pose.pose.orientation
        pose = (float(p.x), float(p.y), _yaw(q.x, q.y, q.z, q.w))
        return st.sec * 1_000_000_000 + st.nanosec, m.child_frame_id, pose

    return generic


# ----------------------------------------------------------------------------- topics


def _typed(topics: dict[str, Topic], msgtype: str) -> list[str]:
    return sorted(name for name, t in topics.items() if t.msgtype == msgtype)


def _pick(topics: dict[str, Topic], wanted: str, msgtype: str, path: Path) -> str:
    """The topic named ``wanted`` (a missing leading ``/`` is forgiven), of ``msgtype``."""
    name = wanted if wanted in topics or wanted.startswith("/") else "/" + wanted
    candidates = _typed(topics, msgtype)
    if name not in topics:
        have = ", ".join(candidates) or "none"
        raise InputError(f"no topic {wanted!r} in the bag ({msgtype} topics: {have})", path)
    if topics[name].msgtype != msgtype:
        raise InputError(f"topic {name} is {topics[name].msgtype}, not {msgtype}", path)
    return name


def _scan_topic(topics: dict[str, Topic], topic: str | None, path: Path) -> str:
    if topic is not None:
        return _pick(topics, topic, SCAN_TYPE, path)
    candidates = _typed(topics, SCAN_TYPE)
    if not candidates:
        have = ", ".join(f"{n} ({t.msgtype})" for n, t in sorted(topics.items())) or "none"
        raise InputError(f"no {SCAN_TYPE} topic in the bag (topics: {have})", path)
    if len(candidates) > 1:
        raise InputError(
            f"several {SCAN_TYPE} topics ({', '.join(candidates)}); choose one with topic=", path
        )
    return candidates[0]


def _odometry_topic(topics: dict[str, Topic], topic: str | None, path: Path) -> str | None:
    if topic is not None:
        return _pick(topics, topic, ODOMETRY_TYPE, path)
    candidates = _typed(topics, ODOMETRY_TYPE)
    if len(candidates) == 1:
        return candidates[0]
    return "/odom" if "/odom" in candidates else None


# ----------------------------------------------------------------------------- tf_static

_Transform = tuple[tuple[float, float, float], tuple[float, float, float, float]]  # t, q (xyzw)
_IDENTITY: _Transform = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))


def _qmul(a: tuple[float, ...], b: tuple[float, ...]) -> tuple[float, float, float, float]:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    )


def _rotate(q: tuple[float, ...], v: tuple[float, ...]) -> tuple[float, float, float]:
    x, y, z, _w = _qmul(_qmul(q, (*v, 0.0)), (-q[0], -q[1], -q[2], q[3]))
    return (x, y, z)


def _compose(a: _Transform, b: _Transform) -> _Transform:
    """``a * b``: ``b`` expressed in the frame that ``a`` maps from."""
    r = _rotate(a[1], b[0])
    return (a[0][0] + r[0], a[0][1] + r[1], a[0][2] + r[2]), _qmul(a[1], b[1])


def _inverse(a: _Transform) -> _Transform:
    qi = (-a[1][0], -a[1][1], -a[1][2], a[1][3])
    t = _rotate(qi, a[0])
    return (-t[0], -t[1], -t[2]), qi


def _frame(name: str) -> str:
    return name.lstrip("/")  # tf2 frames have no leading slash; ROS1 tf ones often did


def _static_transforms(b: _Backend) -> dict[str, tuple[str, _Transform]] | None:
    """``child -> (parent, T_parent_child)`` from ``/tf_static``; None without that topic."""
    names = [n for n, t in b.topics.items() if n == TF_STATIC_TOPIC and t.msgtype == TF_TYPE]
    if not names:
        return None
    tree: dict[str, tuple[str, _Transform]] = {}
    for topic, raw in b.messages(set(names)):
        for tf in b.deserialize(topic, raw).transforms:
            t, q = tf.transform.translation, tf.transform.rotation
            norm = math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w) or 1.0
            tree[_frame(tf.child_frame_id)] = (
                _frame(tf.header.frame_id),
                ((t.x, t.y, t.z), (q.x / norm, q.y / norm, q.z / norm, q.w / norm)),
            )
    return tree


def _to_root(tree: dict[str, tuple[str, _Transform]], frame: str) -> tuple[str, _Transform] | None:
    """``(root, T_root_frame)`` following parents up; None on a cycle."""
    T = _IDENTITY
    seen = {frame}
    while frame in tree:
        parent, T_parent_frame = tree[frame]
        T = _compose(T_parent_frame, T)
        if parent in seen:
            return None
        seen.add(parent)
        frame = parent
    return frame, T


def _laser_offset(
    tree: dict[str, tuple[str, _Transform]] | None, laser_frame: str | None, odom_child: str | None
) -> tuple[str | None, Pose2 | None]:
    """``(base frame, laser pose (x, y, yaw) in it)`` from the static transform tree."""
    if tree is None or laser_frame is None:
        return None, None
    laser = _frame(laser_frame)
    frames = set(tree) | {parent for parent, _ in tree.values()}
    laser_chain = _to_root(tree, laser)
    if laser not in frames or laser_chain is None:
        return None, None
    root, T_root_laser = laser_chain

    def planar(T: _Transform) -> Pose2:
        return (T[0][0], T[0][1], _yaw(*T[1]))

    candidates = [_frame(odom_child)] if odom_child else []
    candidates += [f for f in BASE_FRAMES if f not in candidates]
    for base in candidates:
        chain = _to_root(tree, base) if base in frames else None
        if chain is not None and chain[0] == root:
            return base, planar(_compose(_inverse(chain[1]), T_root_laser))
    if root != laser:
        return root, planar(T_root_laser)
    return None, None


# ----------------------------------------------------------------------------- info and stream


def _gather_info(b: _Backend, path: Path, topic: str | None, odometry_topic: str | None) -> BagInfo:
    scan_topic = _scan_topic(b.topics, topic, path)
    odom_topic = _odometry_topic(b.topics, odometry_topic, path)
    decode = _scan_decoder(b, scan_topic)
    first_stamp = last_stamp = None
    laser_frame = None
    layout = None
    raw = b.first(scan_topic)
    if raw is not None:
        _ns, laser_frame, scan = decode(raw)
        first_stamp = scan.timestamp
        layout = (len(scan.ranges), float(scan.angle_min), float(scan.angle_increment))
        last_raw = b.last(scan_topic)
        last_stamp = decode(last_raw)[2].timestamp if last_raw is not None else first_stamp
    odom_child = None
    if odom_topic is not None:
        raw = b.first(odom_topic)
        if raw is not None:
            odom_child = _odometry_decoder(b, odom_topic)(raw)[1]
    base_frame, offset = _laser_offset(_static_transforms(b), laser_frame, odom_child)
    return BagInfo(
        path=str(path),
        format="ros2" if b.ros2 else "ros1",
        reader=b.name,
        topics=dict(sorted(b.topics.items())),
        scan_topic=scan_topic,
        scan_count=b.topics[scan_topic].count,
        laser_frame=laser_frame,
        base_frame=base_frame,
        laser_offset=offset,
        odometry_topic=odom_topic,
        first_stamp=first_stamp,
        last_stamp=last_stamp,
        first_layout=layout,
    )


class _OdometryMatcher:
    """Attaches to each scan the latest odometry pose stamped at or before it.

    Odometry stamped at or before a scan may be recorded after it, so a scan is
    held back until odometry stamped after it arrives (or the bag ends, or
    :data:`MAX_PENDING` scans wait). Assumes odometry arrives in stamp order,
    as recorders write it; out-of-order odometry is still sorted in.
    """

    def __init__(self) -> None:
        self._stamps: list[int] = []
        self._poses: list[Pose2] = []
        self._pending: deque[tuple[int, Scan]] = deque()

    def _release(self, force: bool = False) -> Iterator[Scan]:
        newest = self._stamps[-1] if self._stamps else -1
        while self._pending:
            stamp, scan = self._pending[0]
            if not (force or newest > stamp or len(self._pending) > MAX_PENDING):
                break
            self._pending.popleft()
            i = bisect.bisect_right(self._stamps, stamp) - 1
            scan.odometry = self._poses[i] if i >= 0 else None
            if i > 64:  # forget odometry that no later scan (in stamp order) can use
                del self._stamps[: i - 1], self._poses[: i - 1]
            yield scan

    def add_odometry(self, stamp: int, pose: Pose2) -> Iterator[Scan]:
        if not self._stamps or stamp >= self._stamps[-1]:
            self._stamps.append(stamp)
            self._poses.append(pose)
        else:
            i = bisect.bisect_right(self._stamps, stamp)
            self._stamps.insert(i, stamp)
            self._poses.insert(i, pose)
        return self._release()

    def add_scan(self, stamp: int, scan: Scan) -> Iterator[Scan]:
        self._pending.append((stamp, scan))
        return self._release()

    def flush(self) -> Iterator[Scan]:
        return self._release(force=True)


def _in_sequence(scans: Iterable[Scan], window: int = REORDER_WINDOW) -> Iterator[Scan]:
    """``scans`` in the order of their sequence numbers, through a buffer of ``window``.

    A scan is held until ``window`` later ones have arrived, then the lowest held
    sequence number goes first (ties: arrival order). Scans without one (ROS2) pass
    straight through, and a sequence number more than ``window`` below the highest
    seen (a restarted publisher) releases everything held first, so only local
    disorder is undone and nothing is ever dropped.
    """
    held: list[tuple[int, int, Scan]] = []
    highest = -1
    for k, scan in enumerate(scans):
        if scan.seq is None or scan.seq < highest - window:
            while held:
                yield heapq.heappop(held)[2]
            highest = -1
            if scan.seq is None:
                yield scan
                continue
        highest = max(highest, scan.seq)
        heapq.heappush(held, (scan.seq, k, scan))
        if len(held) > window:
            yield heapq.heappop(held)[2]
    while held:
        yield heapq.heappop(held)[2]


def _stream(b: _Backend, info: BagInfo) -> Iterator[Scan]:
    return _in_sequence(_stream_stamped(b, info))


def _stream_stamped(b: _Backend, info: BagInfo) -> Iterator[Scan]:
    """The scans in the bag's (time) order, with their odometry."""
    scan_topic, odom_topic = info.scan_topic, info.odometry_topic
    decode = _scan_decoder(b, scan_topic)
    if odom_topic is None:
        for _topic, raw in b.messages({scan_topic}):
            yield decode(raw)[2]
        return
    decode_odom = _odometry_decoder(b, odom_topic)
    matcher = _OdometryMatcher()
    for topic, raw in b.messages({scan_topic, odom_topic}):
        if topic == scan_topic:
            stamp, _frame_id, scan = decode(raw)
            yield from matcher.add_scan(stamp, scan)
        else:
            stamp, _child, pose = decode_odom(raw)
            yield from matcher.add_odometry(stamp, pose)
    yield from matcher.flush()
