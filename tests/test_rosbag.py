"""ROS bag reader: tiny ROS1/ROS2 bags written here with rosbags, then the real bags.

Every field written must come back; the numpy decoders must agree with rosbags'
deserializer; a damaged index falls back to the record walker; bad input is an
InputError naming the file.
"""

from __future__ import annotations

import math
import shutil
import struct
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")

from rosbags.rosbag1 import Writer as Writer1  # noqa: E402
from rosbags.rosbag2 import StoragePlugin  # noqa: E402
from rosbags.rosbag2 import Writer as Writer2  # noqa: E402
from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # noqa: E402

from lidarslam.errors import InputError  # noqa: E402
from lidarslam.io import BagInfo, bag_info, read_bag  # noqa: E402
from lidarslam.io import _ros1, rosbag  # noqa: E402
from lidarslam.types import Scan  # noqa: E402

SCAN, ODOM, TF = "sensor_msgs/msg/LaserScan", "nav_msgs/msg/Odometry", "tf2_msgs/msg/TFMessage"
T0 = 1_700_000_000 * 10**9 + 250_000_000  # ns
DEG = math.pi / 180.0


def f32(x: float) -> float:
    return float(np.float32(x))


# ----------------------------------------------------------------------------- fixture bags

# What the fixture bags hold. Scan 1: 181 beams from -90 deg; scan 2: 180 beams from
# -89.75 deg (the hospital log's two layouts), with a reading beyond range_max.
SCANS = [
    dict(t=T0 + 50_000_000, angle_min=-90 * DEG, inc=DEG, n=181, range_min=0.1, range_max=81.9),
    dict(t=T0 + 10**8, angle_min=-89.75 * DEG, inc=DEG, n=180, range_min=0.05, range_max=30.0),
]
# (stamp, x, y, yaw). The scan at T0+0.1 s is recorded before the odometry of the same stamp.
ODOMS = [(T0, 1.0, 2.0, 0.3), (T0 + 10**8, 1.5, 2.25, -2.9), (T0 + 2 * 10**8, 2.0, 2.5, 3.0)]
LASER_OFFSET = (0.22, 0.05, 0.1)  # base_link -> laser


def scan_ranges(k: int) -> np.ndarray:
    n = SCANS[k]["n"]
    r = (1.0 + 0.01 * np.arange(n) + 0.5 * k).astype(np.float32)
    r[3] = SCANS[k]["range_max"] + 1.83  # max-range reading: no return
    r[4] = np.nan
    return r


def typestore(ros2: bool):
    if ros2:
        return get_typestore(Stores.ROS2_HUMBLE)
    ts = get_typestore(Stores.ROS1_NOETIC)  # has no tf2_msgs: register it as a bag would define it
    ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", TF))
    return ts


def header(ts, t_ns: int, frame: str):
    T = ts.types
    stamp = T["builtin_interfaces/msg/Time"](sec=t_ns // 10**9, nanosec=t_ns % 10**9)
    if "seq" in T["std_msgs/msg/Header"].__dataclass_fields__:
        return T["std_msgs/msg/Header"](seq=7, stamp=stamp, frame_id=frame)
    return T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)


def quaternion(yaw: float, ts):
    q = ts.types["geometry_msgs/msg/Quaternion"]
    return q(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def laserscan(ts, k: int, frame: str = "laser"):
    s = SCANS[k]
    r = scan_ranges(k)
    return ts.types[SCAN](
        header=header(ts, s["t"], frame),
        angle_min=s["angle_min"],
        angle_max=s["angle_min"] + (s["n"] - 1) * s["inc"],
        angle_increment=s["inc"],
        time_increment=0.0001,
        scan_time=0.1,
        range_min=s["range_min"],
        range_max=s["range_max"],
        ranges=r,
        intensities=np.arange(len(r), dtype=np.float32),  # present, to be skipped
    )


def odometry(ts, t_ns: int, x: float, y: float, yaw: float):
    T = ts.types
    v = T["geometry_msgs/msg/Vector3"]
    pose = T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0), orientation=quaternion(yaw, ts)
    )
    twist = T["geometry_msgs/msg/Twist"](linear=v(x=0.3, y=0.0, z=0.0), angular=v(x=0, y=0, z=0.1))
    return T[ODOM](
        header=header(ts, t_ns, "odom"),
        child_frame_id="base_link",
        pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.ones(36)),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.ones(36)),
    )


def transform(ts, parent: str, child: str, x: float, y: float, yaw: float, z: float = 0.0):
    T = ts.types
    tf = T["geometry_msgs/msg/Transform"](
        translation=T["geometry_msgs/msg/Vector3"](x=x, y=y, z=z), rotation=quaternion(yaw, ts)
    )
    return T["geometry_msgs/msg/TransformStamped"](
        header=header(ts, T0, parent), child_frame_id=child, transform=tf
    )


def bag_messages(ts, *, odom=True, tf_static=True, extra_scan_topic=None, scan_topic="/scan"):
    """``(topic, msgtype, time, message)`` in recording order."""
    out = []
    if tf_static:
        tfs = [transform(ts, "base_link", "laser", *LASER_OFFSET)]
        out.append(("/tf_static", TF, T0, ts.types[TF](transforms=tfs)))
    if odom:
        out.append(("/odom", ODOM, ODOMS[0][0], odometry(ts, *ODOMS[0])))
    out.append((scan_topic, SCAN, SCANS[0]["t"], laserscan(ts, 0)))
    out.append((scan_topic, SCAN, SCANS[1]["t"], laserscan(ts, 1)))
    if odom:
        out.append(("/odom", ODOM, ODOMS[1][0], odometry(ts, *ODOMS[1])))
        out.append(("/odom", ODOM, ODOMS[2][0], odometry(ts, *ODOMS[2])))
    if extra_scan_topic:
        out.append((extra_scan_topic, SCAN, SCANS[0]["t"] + 1, laserscan(ts, 0, "rear_laser")))
    return out


def write_ros1(path: Path, compression=None, **kw) -> Path:
    ts = typestore(ros2=False)
    w = Writer1(path)
    if compression is not None:
        w.set_compression(compression)
    with w:
        conns = {}
        for topic, typ, t, msg in bag_messages(ts, **kw):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, typ, typestore=ts)
            w.write(conns[topic], t, ts.serialize_ros1(msg, typ))
    return path


def write_ros2(path: Path, storage=StoragePlugin.SQLITE3, **kw) -> Path:
    ts = typestore(ros2=True)
    with Writer2(path, version=9, storage_plugin=storage) as w:
        conns = {}
        for topic, typ, t, msg in bag_messages(ts, **kw):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, typ, typestore=ts)
            w.write(conns[topic], t, ts.serialize_cdr(msg, typ))
    return path


@pytest.fixture
def ros1_bag(tmp_path: Path) -> Path:
    return write_ros1(tmp_path / "tiny.bag")


# ----------------------------------------------------------------------------- round trips


def check_info(info: BagInfo, fmt: str, *, odom=True, tf_static=True):
    assert info.format == fmt
    assert info.scan_topic == "/scan" and info.scan_count == 2
    assert info.topics["/scan"] == (SCAN, 2)
    assert info.laser_frame == "laser"
    assert info.first_stamp == pytest.approx(SCANS[0]["t"] * 1e-9, abs=1e-6)
    assert info.last_stamp == pytest.approx(SCANS[1]["t"] * 1e-9, abs=1e-6)
    if odom:
        assert info.odometry_topic == "/odom" and info.topics["/odom"] == (ODOM, 3)
    else:
        assert info.odometry_topic is None
    assert info.first_layout == (181, f32(SCANS[0]["angle_min"]), f32(DEG))
    assert not info.spread_like_a_converted_carmen_log
    if tf_static:
        assert info.base_frame == "base_link"
        assert info.laser_offset == pytest.approx(LASER_OFFSET, abs=1e-12)
    else:
        assert info.base_frame is None and info.laser_offset is None


def check_scans(scans, *, odom=True):
    assert len(scans) == 2
    for k, (s, want) in enumerate(zip(scans, SCANS)):
        sec, nsec = divmod(want["t"], 10**9)
        assert s.timestamp == sec + nsec * 1e-9
        assert s.ranges.dtype == np.float64
        np.testing.assert_array_equal(s.ranges, scan_ranges(k).astype(np.float64))
        assert s.angle_min == f32(want["angle_min"])
        assert s.angle_increment == f32(want["inc"])
        assert s.range_min == f32(want["range_min"])
        assert s.range_max == f32(want["range_max"])
        valid = s.valid()
        assert not valid[3] and not valid[4] and valid[5]  # beyond range_max, NaN, normal
    if odom:
        # scan 1 (T0+0.05): odometry of T0; scan 2 (T0+0.1): the odometry of the same
        # stamp, although the bag records it after the scan.
        for s, (_t, x, y, yaw) in zip(scans, ODOMS[:2]):
            assert s.odometry == pytest.approx((x, y, yaw), abs=1e-12)
    else:
        assert all(s.odometry is None for s in scans)


def test_ros1_round_trip(ros1_bag: Path):
    info = bag_info(ros1_bag)
    check_info(info, "ros1")
    assert info.reader == "rosbags"
    scans = read_bag(ros1_bag)
    assert len(scans) == 2 and scans.info == info
    check_scans(list(scans))
    check_scans(list(scans))  # iterable more than once


def test_ros1_bz2_and_lz4_chunks(tmp_path: Path):
    for fmt in (Writer1.CompressionFormat.BZ2, Writer1.CompressionFormat.LZ4):
        p = write_ros1(tmp_path / f"{fmt.name}.bag", compression=fmt)
        check_info(bag_info(p), "ros1")
        check_scans(list(read_bag(p)))
        check_scans(list(rosbag.BagScans(_walker_info(p))))


@pytest.mark.parametrize("storage", [StoragePlugin.SQLITE3, StoragePlugin.MCAP])
def test_ros2_round_trip(tmp_path: Path, storage):
    bag = write_ros2(tmp_path / "tiny2", storage=storage)
    (storage_file,) = [p for p in bag.iterdir() if p.suffix in (".db3", ".mcap")]
    for path in (bag, bag / "metadata.yaml", storage_file):
        info = bag_info(path)
        check_info(info, "ros2")
        check_scans(list(read_bag(path)))


def test_without_odometry_or_tf_static(tmp_path: Path):
    p = write_ros1(tmp_path / "bare.bag", odom=False, tf_static=False)
    check_info(bag_info(p), "ros1", odom=False, tf_static=False)
    check_scans(list(read_bag(p)), odom=False)
    q = write_ros2(tmp_path / "bare2", odom=False, tf_static=False)
    check_scans(list(read_bag(q)), odom=False)


def test_odometry_can_be_skipped(ros1_bag: Path):
    scans = read_bag(ros1_bag, odometry=False)
    assert scans.info.odometry_topic is None
    check_scans(list(scans), odom=False)


def test_carmen_angle_convention(ros1_bag: Path):
    """"carmen": 1 deg steps for 180/181 beams from the message's angle_min, the rest as read."""
    as_read = list(read_bag(ros1_bag))
    scans = read_bag(ros1_bag, angle_convention="carmen")
    assert scans.angle_convention == "carmen"
    got = list(scans)
    for s, r in zip(got, as_read):
        assert s.angle_increment == math.pi / 180 != r.angle_increment  # the float32 of 1 deg before
        assert s.angle_min == r.angle_min and s.timestamp == r.timestamp and s.odometry == r.odometry
        np.testing.assert_array_equal(s.ranges, r.ranges)
    uniform = Scan(0.0, np.ones(359), -math.pi / 2, math.pi / 358)
    assert rosbag._carmen_angles(uniform) is uniform  # beam counts CARMEN has no rule for
    for n, step in ((180, 1.0), (181, 1.0), (360, 0.5), (361, 0.5)):
        s = rosbag._carmen_angles(Scan(0.0, np.ones(n), -math.pi / 2, math.pi / (n - 1)))
        assert s.angle_increment == math.radians(step)
    with pytest.raises(ValueError, match="angle convention"):
        read_bag(ros1_bag, angle_convention="uniform")


def test_run_notes_a_converted_carmen_layout(tmp_path: Path, monkeypatch, capsys):
    """`run` on a bag whose 180 beams are spread over pi/179 (a converted FLASER log)
    says how to read them at CARMEN's 1 deg; not when the convention is given."""
    from lidarslam import cli

    spread = [dict(SCANS[0], n=180, inc=math.pi / 179), dict(SCANS[1], n=180, inc=math.pi / 179)]
    monkeypatch.setattr(sys.modules[__name__], "SCANS", spread)
    bag = write_ros1(tmp_path / "converted.bag")
    assert bag_info(bag).spread_like_a_converted_carmen_log
    cli._load_input(bag)
    note = capsys.readouterr().err
    assert "converted.bag's scans have 180 beams 1.0056 deg apart" in note and "--angle-convention carmen" in note
    for given in ("message", "carmen"):
        cli._load_input(bag, angle_convention=given)
        assert capsys.readouterr().err == ""


def test_streams_lazily(ros1_bag: Path):
    it = iter(read_bag(ros1_bag))
    first = next(it)
    assert first.timestamp == pytest.approx(SCANS[0]["t"] * 1e-9)
    it.close()  # closes the reader


# ----------------------------------------------------------------------------- topics


def test_topic_selection(tmp_path: Path):
    p = write_ros1(tmp_path / "two.bag", extra_scan_topic="/scan_rear")
    with pytest.raises(InputError, match=r"several .*LaserScan.*/scan, /scan_rear.*topic=") as e:
        read_bag(p)
    assert e.value.path == str(p)
    rear = list(read_bag(p, topic="/scan_rear"))
    assert len(rear) == 1 and bag_info(p, "scan_rear").laser_frame == "rear_laser"
    check_scans(list(read_bag(p, topic="scan")))  # the leading slash may be left out
    with pytest.raises(InputError, match=r"no topic '/nope'.*/scan, /scan_rear"):
        read_bag(p, topic="/nope")
    with pytest.raises(InputError, match=r"/odom is nav_msgs/msg/Odometry, not sensor_msgs/"):
        read_bag(p, topic="/odom")
    with pytest.raises(InputError, match=r"no topic '/wheels'.*Odometry topics: /odom"):
        read_bag(p, topic="/scan", odometry_topic="/wheels")
    with pytest.raises(InputError, match="is sensor_msgs/msg/LaserScan, not nav_msgs/msg/Odometry"):
        read_bag(p, topic="/scan", odometry_topic="/scan")


def test_no_laserscan_topic(tmp_path: Path):
    ts = typestore(ros2=False)
    q = tmp_path / "odom_only.bag"
    with Writer1(q) as w:
        c = w.add_connection("/odom", ODOM, typestore=ts)
        w.write(c, T0, ts.serialize_ros1(odometry(ts, *ODOMS[0]), ODOM))
    with pytest.raises(InputError, match=r"no sensor_msgs/msg/LaserScan topic.*/odom \(nav_msgs/"):
        bag_info(q)


def test_several_odometry_topics_prefer_odom():
    topics = {"/odom": rosbag.Topic(ODOM, 1), "/odom_raw": rosbag.Topic(ODOM, 1)}
    assert rosbag._odometry_topic(topics, None, Path("x")) == "/odom"
    del topics["/odom"]
    topics["/wheel_odom"] = rosbag.Topic(ODOM, 1)
    assert rosbag._odometry_topic(topics, None, Path("x")) is None


# ----------------------------------------------------------------------------- laser offset


def test_laser_offset_composes_chains():
    def tf(x, y, yaw, z=0.0):
        return ((x, y, z), (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)))

    tree = {
        "base_link": ("base_footprint", tf(0.0, 0.0, 0.0, z=0.1)),
        "mount": ("base_link", tf(0.1, 0.0, math.pi / 2)),
        "laser": ("mount", tf(0.2, 0.0, 0.25)),
        "camera": ("base_link", tf(0.3, 0.0, 0.0)),
    }
    base, off = rosbag._laser_offset(tree, "laser", "base_link")
    assert base == "base_link" and off == pytest.approx((0.1, 0.2, math.pi / 2 + 0.25), abs=1e-12)
    # no odometry: base_link is preferred over the root (base_footprint)
    assert rosbag._laser_offset(tree, "/laser", None)[0] == "base_link"
    # the base need not be an ancestor of the laser: laser seen from the camera
    base, off = rosbag._laser_offset(tree, "laser", "camera")
    assert base == "camera" and off == pytest.approx((-0.2, 0.2, math.pi / 2 + 0.25), abs=1e-12)
    # no base frame in the tree: the root of the laser's chain
    tree2 = {"laser": ("robot", tf(0.5, -0.1, -0.3))}
    assert rosbag._laser_offset(tree2, "laser", None) == ("robot", pytest.approx((0.5, -0.1, -0.3)))
    assert rosbag._laser_offset(tree, "other_laser", "base_link") == (None, None)
    assert rosbag._laser_offset(None, "laser", "base_link") == (None, None)
    assert rosbag._laser_offset({}, "laser", "base_link") == (None, None)
    cyclic = {"a": ("b", tf(1, 0, 0)), "b": ("a", tf(1, 0, 0)), "laser": ("a", tf(0, 0, 0))}
    assert rosbag._laser_offset(cyclic, "laser", None) == (None, None)


def test_laser_offset_chain_in_a_bag(tmp_path: Path):
    ts = typestore(ros2=False)
    p = tmp_path / "chain.bag"
    with Writer1(p) as w:
        tfs = [
            transform(ts, "base_footprint", "base_link", 0.0, 0.0, 0.0, z=0.2),
            transform(ts, "base_link", "laser_mount", 0.1, 0.0, math.pi / 2),
        ]
        c = w.add_connection("/tf_static", TF, typestore=ts)
        w.write(c, T0, ts.serialize_ros1(ts.types[TF](transforms=tfs), TF))
        # a second latched message (another publisher) adds the last link
        tfs = [transform(ts, "laser_mount", "laser", 0.2, 0.0, 0.0)]
        w.write(c, T0 + 1, ts.serialize_ros1(ts.types[TF](transforms=tfs), TF))
        c = w.add_connection("/scan", SCAN, typestore=ts)
        w.write(c, SCANS[0]["t"], ts.serialize_ros1(laserscan(ts, 0, "/laser"), SCAN))
    info = bag_info(p)
    assert info.laser_frame == "/laser" and info.base_frame == "base_link"
    assert info.laser_offset == pytest.approx((0.1, 0.2, math.pi / 2), abs=1e-12)


# ----------------------------------------------------------------------------- odometry matching


def test_odometry_matcher_orders_and_bounds():
    m = rosbag._OdometryMatcher()
    def mk(t):
        return rosbag.Scan(timestamp=t, ranges=np.ones(3), angle_min=0.0, angle_increment=0.1)

    out = list(m.add_scan(5, mk(5)))  # before any odometry: held back
    assert out == []
    out += m.add_odometry(3, (3.0, 0.0, 0.0))
    out += m.add_odometry(1, (1.0, 0.0, 0.0))  # out of order: sorted in
    assert out == []
    out += m.add_odometry(6, (6.0, 0.0, 0.0))  # stamped after the scan: release it
    assert [s.odometry[0] for s in out] == [3.0]
    out = list(m.add_scan(0, mk(0)))  # no odometry stamped at or before 0
    out += m.flush()
    assert out[0].odometry is None
    # a scan never followed by odometry waits at most MAX_PENDING scans
    m = rosbag._OdometryMatcher()
    list(m.add_odometry(0, (0.0, 0.0, 0.0)))
    got = []
    for k in range(rosbag.MAX_PENDING + 10):
        got += m.add_scan(k + 1, mk(k + 1))
    assert len(got) == 10 and all(s.odometry == (0.0, 0.0, 0.0) for s in got)
    assert len(got) + len(list(m.flush())) == rosbag.MAX_PENDING + 10


def test_scans_are_put_back_in_sequence_order():
    def mk(seq, t=0.0):
        return rosbag.Scan(timestamp=t, ranges=np.ones(3), angle_min=0.0, angle_increment=0.1, seq=seq)

    def order(seqs, window=4):
        return [s.seq for s in rosbag._in_sequence((mk(q) for q in seqs), window)]

    assert order([0, 1, 4, 5, 2, 3, 6, 9, 7, 8]) == list(range(10))
    assert order([0, 2, 2, 1]) == [0, 1, 2, 2]
    # ties keep arrival order
    got = list(rosbag._in_sequence([mk(3, 0.5), mk(3, 0.25), mk(1)], 4))
    assert [(s.seq, s.timestamp) for s in got] == [(1, 0.0), (3, 0.5), (3, 0.25)]
    # displaced farther than the window: still delivered, just not reordered
    assert sorted(order([5, 6, 7, 8, 9, 10, 0], window=2)) == [0, 5, 6, 7, 8, 9, 10]
    # a restarted publisher (seq falls far back): what came before goes first
    assert order([100, 102, 101, 0, 2, 1], window=4) == [100, 101, 102, 0, 1, 2]
    # no sequence numbers (ROS2): arrival order
    plain = [rosbag.Scan(timestamp=t, ranges=np.ones(3), angle_min=0.0, angle_increment=0.1) for t in (2.0, 1.0)]
    assert [s.timestamp for s in rosbag._in_sequence(plain)] == [2.0, 1.0]
    assert list(rosbag._in_sequence([])) == []


def test_ros1_bag_read_in_seq_order(tmp_path: Path):
    """A bag whose stamps disagree with the sensor's order yields seq order, stamps kept."""
    ts = typestore(False)
    path = tmp_path / "shuffled.bag"
    stamps = [T0 + k * 10**8 for k in range(6)]
    seqs = [0, 1, 3, 2, 5, 4]  # recorded (time order) vs taken
    with Writer1(path) as w:
        c = w.add_connection("/scan", SCAN, typestore=ts)
        for t, q in zip(stamps, seqs):
            msg = laserscan(ts, 0)
            msg.header.stamp.sec, msg.header.stamp.nanosec = t // 10**9, t % 10**9
            msg.header.seq = q
            w.write(c, t, ts.serialize_ros1(msg, SCAN))
    got = list(read_bag(path))
    assert [s.seq for s in got] == list(range(6))
    assert [round((s.timestamp - T0 * 1e-9) * 10) for s in got] == [0, 1, 3, 2, 5, 4]


# ----------------------------------------------------------------------------- decoders


def test_fast_decoders_match_rosbags(ros1_bag: Path):
    ts = typestore(ros2=False)
    for k in range(2):
        raw = bytes(ts.serialize_ros1(laserscan(ts, k, frame="some/frame"), SCAN))
        fast = _ros1.decode_laserscan(raw)
        ref = ts.deserialize_ros1(raw, SCAN)
        stamp = ref.header.stamp
        assert (fast.sec, fast.nsec, fast.frame_id) == (stamp.sec, stamp.nanosec, "some/frame")
        assert (fast.angle_min, fast.angle_increment) == (ref.angle_min, ref.angle_increment)
        assert (fast.range_min, fast.range_max) == (ref.range_min, ref.range_max)
        np.testing.assert_array_equal(fast.ranges, ref.ranges.astype(np.float64))
        with pytest.raises(_ros1.BagFormatError):
            _ros1.decode_laserscan(raw[: len(raw) // 2])
    raw = bytes(ts.serialize_ros1(odometry(ts, *ODOMS[1]), ODOM))
    fast, ref = _ros1.decode_odometry(raw), ts.deserialize_ros1(raw, ODOM)
    p, q = ref.pose.pose.position, ref.pose.pose.orientation
    assert fast.child_frame_id == ref.child_frame_id and fast.frame_id == ref.header.frame_id
    assert fast.position == (p.x, p.y, p.z) and fast.orientation == (q.x, q.y, q.z, q.w)
    with pytest.raises(_ros1.BagFormatError):
        _ros1.decode_odometry(raw[:40])
    # the md5 sums that select the fast path are the standard ones
    noetic = get_typestore(Stores.ROS1_NOETIC)
    assert noetic.generate_msgdef(SCAN)[1] == _ros1.LASERSCAN_MD5
    assert noetic.generate_msgdef(ODOM)[1] == _ros1.ODOMETRY_MD5


def generic_only(monkeypatch):
    """Make the reader use rosbags' deserializer for everything."""
    monkeypatch.setattr(rosbag, "LASERSCAN_MD5", "no fast path")
    monkeypatch.setattr(rosbag, "ODOMETRY_MD5", "no fast path")

    def unused(raw):
        raise AssertionError("the fast decoder was used")

    monkeypatch.setattr(rosbag, "decode_laserscan", unused)
    monkeypatch.setattr(rosbag, "decode_odometry", unused)


def assert_same_scans(a, b):
    assert len(a) == len(b)
    for s, t in zip(a, b):
        for name in ("timestamp", "angle_min", "angle_increment", "range_min", "range_max"):
            assert getattr(s, name) == getattr(t, name), name
        assert s.odometry == t.odometry
        np.testing.assert_array_equal(s.ranges, t.ranges)


def test_fast_path_equals_generic_path(ros1_bag: Path, monkeypatch):
    fast = list(read_bag(ros1_bag))
    generic_only(monkeypatch)
    assert_same_scans(fast, list(read_bag(ros1_bag)))


def test_normalize_msgtype():
    assert _ros1.normalize_msgtype("sensor_msgs/LaserScan") == SCAN
    assert _ros1.normalize_msgtype(SCAN) == SCAN
    assert _ros1.normalize_msgtype("Header") == "Header"


# ----------------------------------------------------------------------------- damaged bags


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


def _walker_info(path: Path) -> BagInfo:
    b = rosbag._WalkerBackend(path)
    return rosbag._gather_info(b, path, None, None)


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


# ----------------------------------------------------------------------------- real bags


@pytest.fixture(scope="module")
def real(request):
    """``name -> (BagInfo, scans, seconds to read)``, each bag read once."""
    cache: dict[str, tuple] = {}

    def get(path: Path):
        if not path.exists():
            pytest.skip(f"{path} is not in the data folder")
        if path not in cache:
            t = time.perf_counter()
            scans = read_bag(path)
            got = list(scans)
            seconds = time.perf_counter() - t
            cache[path] = (scans.info, got, seconds)
            print(f"\n{path.name}: {len(got)} scans read in {seconds:.2f} s ({scans.info.reader})")
        return cache[path]

    return get


def test_real_intel(shared_data: Path, real):
    info, scans, seconds = real(shared_data / "intel" / "intel.orig.bag")
    assert info.scan_count == len(scans) == 13631
    assert info.laser_offset == (0.0, 0.0, 0.0) and info.base_frame == "base_link"
    assert info.first_stamp == pytest.approx(976052857.34, abs=0.01)
    assert info.last_stamp == pytest.approx(976055548.63, abs=0.01)
    # sensor order: header.seq 0..13630 in turn, while the stamps step back 631 times
    # (the bag itself is in stamp order; its stamps are the log's bursty IPC times)
    assert [s.seq for s in scans] == list(range(13631))
    stamps = np.array([s.timestamp for s in scans])
    assert np.count_nonzero(np.diff(stamps) < 0) == 631
    assert stamps.min() == info.first_stamp and stamps.max() == info.last_stamp
    assert {len(s.ranges) for s in scans} == {180}
    assert info.spread_like_a_converted_carmen_log
    (inc,) = {s.angle_increment for s in scans}  # one layout throughout
    assert inc == pytest.approx(math.pi / 179, abs=1e-8)  # the converter's spacing; CARMEN's is 1 deg:
    assert next(iter(read_bag(info.path, odometry=False, angle_convention="carmen"))).angle_increment == math.pi / 180
    assert {s.range_max for s in scans} == {80.0}
    ranges = np.concatenate([s.ranges for s in scans])
    assert ranges.max() == pytest.approx(81.83, abs=1e-4)  # max-range readings: no return
    assert not any(s.valid()[s.ranges >= 80.0].any() for s in scans[:500])
    assert all(s.odometry is not None for s in scans)


def test_real_fr079(shared_data: Path, real):
    info, scans, _ = real(shared_data / "fr079" / "fr079.orig.bag")
    assert info.scan_count == len(scans) == 4934
    assert info.laser_offset == pytest.approx((0.04, 0.0, 0.0), abs=1e-9)
    assert {len(s.ranges) for s in scans} == {360}
    assert info.spread_like_a_converted_carmen_log
    assert info.first_stamp == pytest.approx(1211.52, abs=0.01)
    assert info.last_stamp == pytest.approx(2272.97, abs=0.01)
    # the first odometry message is stamped 10 ms after the first scan
    assert scans[0].odometry is None and all(s.odometry is not None for s in scans[1:])


def test_real_fr_clinic_mixed_layouts(shared_data: Path, real):
    info, scans, _ = real(shared_data / "fr-clinic" / "fr-clinic_robotlaser.orig.bag")
    assert info.scan_count == len(scans) == 6917
    assert info.laser_offset == pytest.approx((0.22, 0.0, 0.0), abs=1e-9)
    layouts = {(len(s.ranges), round(math.degrees(s.angle_min), 3)) for s in scans}
    assert layouts == {(181, -90.0), (180, -89.75), (180, -89.5), (180, -89.25)}
    assert {round(math.degrees(s.angle_increment), 4) for s in scans} == {1.0}
    assert not info.spread_like_a_converted_carmen_log  # its messages carry the laser's angles
    assert info.first_stamp == pytest.approx(1232658478.16, abs=0.01)
    assert info.last_stamp == pytest.approx(1232663298.32, abs=0.01)


def test_real_ccny_demo_with_broken_index(shared_data: Path, real):
    info, scans, _ = real(shared_data / "ccny-scan-tools-demo" / "demo.bag")
    assert info.reader == "ros1-walker"
    assert info.scan_count == len(scans) == 360
    assert {len(s.ranges) for s in scans} == {681}
    assert info.laser_frame == "/laser" and info.laser_offset is None
    assert info.odometry_topic is None
    assert scans[0].angle_min == pytest.approx(-2.0862, abs=1e-4)
    assert scans[0].angle_increment == pytest.approx(0.006136, abs=1e-6)
    assert (scans[0].range_min, scans[0].range_max) == (pytest.approx(0.02), pytest.approx(5.6))
    assert info.first_stamp == pytest.approx(1282836370.97, abs=0.01)
    assert info.last_stamp == pytest.approx(1282836406.79, abs=0.01)


def test_real_relations_match_scan_stamps(shared_data: Path, real):
    from lidarslam.io import read_relations

    rel_path = shared_data / "intel" / "intel.relations"
    if not rel_path.exists():
        pytest.skip(f"{rel_path} is not in the data folder")
    _info, scans, _ = real(shared_data / "intel" / "intel.orig.bag")
    stamps = np.sort([s.timestamp for s in scans])
    rel = read_relations(rel_path)
    t = np.concatenate([rel.t1, rel.t2])
    i = np.clip(np.searchsorted(stamps, t), 1, len(stamps) - 1)
    nearest = np.minimum(np.abs(stamps[i] - t), np.abs(stamps[i - 1] - t))
    assert nearest.max() < 1e-4


def test_real_fast_path_equals_rosbags(shared_data: Path, real, monkeypatch):
    path = shared_data / "fr-clinic" / "fr-clinic_robotlaser.orig.bag"
    _info, fast, _ = real(path)
    generic_only(monkeypatch)
    assert_same_scans(fast, list(read_bag(path)))
