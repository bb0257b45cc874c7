"""ROS bag reader on the tiny ROS1/ROS2 bags of :mod:`tiny_bags`.

Every field written must come back (round trips, topics, laser offset, odometry
matching and sequence order); the numpy decoders must agree with rosbags'
deserializer. Damaged bags: ``test_rosbag_damaged.py``; the real bags:
``test_rosbag_real.py``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")

from rosbags.rosbag1 import Writer as Writer1  # noqa: E402
from rosbags.rosbag2 import StoragePlugin  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

import tiny_bags  # noqa: E402
from lidarslam.errors import InputError  # noqa: E402
from lidarslam.io import BagInfo, bag_info, read_bag  # noqa: E402
from lidarslam.io import _ros1, rosbag  # noqa: E402
from lidarslam.io.rosbag.backends import _WalkerBackend  # noqa: E402
from lidarslam.io.rosbag.info import _gather_info, _odometry_topic  # noqa: E402
from lidarslam.io.rosbag.stream import MAX_PENDING, _carmen_angles, _in_sequence, _OdometryMatcher  # noqa: E402
from lidarslam.io.rosbag.tf import _laser_offset  # noqa: E402
from lidarslam.types import Scan  # noqa: E402
from tiny_bags import (  # noqa: E402
    ODOM,
    ODOMS,
    SCAN,
    SCANS,
    T0,
    TF,
    assert_same_scans,
    check_info,
    check_scans,
    generic_only,
    laserscan,
    odometry,
    transform,
    typestore,
    write_ros1,
    write_ros2,
)


@pytest.fixture
def ros1_bag(tmp_path: Path) -> Path:
    return write_ros1(tmp_path / "tiny.bag")


def _walker_info(path: Path) -> BagInfo:
    b = _WalkerBackend(path)
    return _gather_info(b, path, None, None)


# ----------------------------------------------------------------------------- round trips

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
    assert _carmen_angles(uniform) is uniform  # beam counts CARMEN has no rule for
    for n, step in ((180, 1.0), (181, 1.0), (360, 0.5), (361, 0.5)):
        s = _carmen_angles(Scan(0.0, np.ones(n), -math.pi / 2, math.pi / (n - 1)))
        assert s.angle_increment == math.radians(step)
    with pytest.raises(ValueError, match="angle convention"):
        read_bag(ros1_bag, angle_convention="uniform")


def test_run_notes_a_converted_carmen_layout(tmp_path: Path, monkeypatch, capsys):
    """`run` on a bag whose 180 beams are spread over pi/179 (a converted FLASER log)
    says how to read them at CARMEN's 1 deg; not when the convention is given."""
    from lidarslam import cli_input

    spread = [dict(SCANS[0], n=180, inc=math.pi / 179), dict(SCANS[1], n=180, inc=math.pi / 179)]
    monkeypatch.setattr(tiny_bags, "SCANS", spread)
    bag = write_ros1(tmp_path / "converted.bag")
    assert bag_info(bag).spread_like_a_converted_carmen_log
    cli_input.load_input(bag)
    note = capsys.readouterr().err
    assert "converted.bag's scans have 180 beams 1.0056 deg apart" in note and "--angle-convention carmen" in note
    for given in ("message", "carmen"):
        cli_input.load_input(bag, angle_convention=given)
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
    assert _odometry_topic(topics, None, Path("x")) == "/odom"
    del topics["/odom"]
    topics["/wheel_odom"] = rosbag.Topic(ODOM, 1)
    assert _odometry_topic(topics, None, Path("x")) is None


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
    base, off = _laser_offset(tree, "laser", "base_link")
    assert base == "base_link" and off == pytest.approx((0.1, 0.2, math.pi / 2 + 0.25), abs=1e-12)
    # no odometry: base_link is preferred over the root (base_footprint)
    assert _laser_offset(tree, "/laser", None)[0] == "base_link"
    # the base need not be an ancestor of the laser: laser seen from the camera
    base, off = _laser_offset(tree, "laser", "camera")
    assert base == "camera" and off == pytest.approx((-0.2, 0.2, math.pi / 2 + 0.25), abs=1e-12)
    # no base frame in the tree: the root of the laser's chain
    tree2 = {"laser": ("robot", tf(0.5, -0.1, -0.3))}
    assert _laser_offset(tree2, "laser", None) == ("robot", pytest.approx((0.5, -0.1, -0.3)))
    assert _laser_offset(tree, "other_laser", "base_link") == (None, None)
    assert _laser_offset(None, "laser", "base_link") == (None, None)
    assert _laser_offset({}, "laser", "base_link") == (None, None)
    cyclic = {"a": ("b", tf(1, 0, 0)), "b": ("a", tf(1, 0, 0)), "laser": ("a", tf(0, 0, 0))}
    assert _laser_offset(cyclic, "laser", None) == (None, None)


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
    m = _OdometryMatcher()
    def mk(t):
        return Scan(timestamp=t, ranges=np.ones(3), angle_min=0.0, angle_increment=0.1)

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
    m = _OdometryMatcher()
    list(m.add_odometry(0, (0.0, 0.0, 0.0)))
    got = []
    for k in range(MAX_PENDING + 10):
        got += m.add_scan(k + 1, mk(k + 1))
    assert len(got) == 10 and all(s.odometry == (0.0, 0.0, 0.0) for s in got)
    assert len(got) + len(list(m.flush())) == MAX_PENDING + 10


def test_scans_are_put_back_in_sequence_order():
    def mk(seq, t=0.0):
        return Scan(timestamp=t, ranges=np.ones(3), angle_min=0.0, angle_increment=0.1, seq=seq)

    def order(seqs, window=4):
        return [s.seq for s in _in_sequence((mk(q) for q in seqs), window)]

    assert order([0, 1, 4, 5, 2, 3, 6, 9, 7, 8]) == list(range(10))
    assert order([0, 2, 2, 1]) == [0, 1, 2, 2]
    # ties keep arrival order
    got = list(_in_sequence([mk(3, 0.5), mk(3, 0.25), mk(1)], 4))
    assert [(s.seq, s.timestamp) for s in got] == [(1, 0.0), (3, 0.5), (3, 0.25)]
    # displaced farther than the window: still delivered, just not reordered
    assert sorted(order([5, 6, 7, 8, 9, 10, 0], window=2)) == [0, 5, 6, 7, 8, 9, 10]
    # a restarted publisher (seq falls far back): what came before goes first
    assert order([100, 102, 101, 0, 2, 1], window=4) == [100, 101, 102, 0, 1, 2]
    # no sequence numbers (ROS2): arrival order
    plain = [Scan(timestamp=t, ranges=np.ones(3), angle_min=0.0, angle_increment=0.1) for t in (2.0, 1.0)]
    assert [s.timestamp for s in _in_sequence(plain)] == [2.0, 1.0]
    assert list(_in_sequence([])) == []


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


def test_fast_path_equals_generic_path(ros1_bag: Path, monkeypatch):
    fast = list(read_bag(ros1_bag))
    generic_only(monkeypatch)
    assert_same_scans(fast, list(read_bag(ros1_bag)))


def test_normalize_msgtype():
    assert _ros1.normalize_msgtype("sensor_msgs/LaserScan") == SCAN
    assert _ros1.normalize_msgtype(SCAN) == SCAN
    assert _ros1.normalize_msgtype("Header") == "Header"
