"""Tiny ROS1/ROS2 bags for the bag reader's tests, written with rosbags.

What the bags hold (:data:`SCANS`, :data:`ODOMS`, :data:`LASER_OFFSET`), the
messages and how they are written (:func:`write_ros1`, :func:`write_ros2`), and
the checks that every field written comes back (:func:`check_info`,
:func:`check_scans`, :func:`assert_same_scans`). Test modules call
``pytest.importorskip("rosbags")`` before importing this one.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from lidarslam.io import BagInfo
from lidarslam.io.rosbag import messages

SCAN, ODOM, TF = "sensor_msgs/msg/LaserScan", "nav_msgs/msg/Odometry", "tf2_msgs/msg/TFMessage"
T0 = 1_700_000_000 * 10**9 + 250_000_000  # ns
DEG = math.pi / 180.0


def f32(x: float) -> float:
    return float(np.float32(x))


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


def write_messages(w, ts, serialize, **kw) -> None:
    """Write :func:`bag_messages` to the open writer ``w``, one connection per topic."""
    conns = {}
    for topic, typ, t, msg in bag_messages(ts, **kw):
        if topic not in conns:
            conns[topic] = w.add_connection(topic, typ, typestore=ts)
        w.write(conns[topic], t, serialize(msg, typ))


def write_ros1(path: Path, compression=None, **kw) -> Path:
    ts = typestore(ros2=False)
    w = Writer1(path)
    if compression is not None:
        w.set_compression(compression)
    with w:
        write_messages(w, ts, ts.serialize_ros1, **kw)
    return path


def write_ros2(path: Path, storage=StoragePlugin.SQLITE3, **kw) -> Path:
    ts = typestore(ros2=True)
    with Writer2(path, version=9, storage_plugin=storage) as w:
        write_messages(w, ts, ts.serialize_cdr, **kw)
    return path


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


def generic_only(monkeypatch):
    """Make the reader use rosbags' deserializer for everything."""
    monkeypatch.setattr(messages, "LASERSCAN_MD5", "no fast path")
    monkeypatch.setattr(messages, "ODOMETRY_MD5", "no fast path")

    def unused(raw):
        raise AssertionError("the fast decoder was used")

    monkeypatch.setattr(messages, "decode_laserscan", unused)
    monkeypatch.setattr(messages, "decode_odometry", unused)


def assert_same_scans(a, b):
    assert len(a) == len(b)
    for s, t in zip(a, b):
        for name in ("timestamp", "angle_min", "angle_increment", "range_min", "range_max"):
            assert getattr(s, name) == getattr(t, name), name
        assert s.odometry == t.odometry
        np.testing.assert_array_equal(s.ranges, t.ranges)
