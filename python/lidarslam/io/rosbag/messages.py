"""One message at a time: a LaserScan into a Scan, an Odometry into a pose.

Each ``sensor_msgs/msg/LaserScan`` becomes one :class:`~lidarslam.types.Scan`
with the message's own beam layout (``angle_min``, ``angle_increment``,
``range_min``, ``range_max``), ``header.stamp`` as its timestamp and
``header.seq`` (None for ROS2). Each ``nav_msgs/msg/Odometry`` becomes the planar
pose ``(x, y, yaw)`` of its ``child_frame_id``. ROS1 messages of the standard
md5sum are decoded with numpy (:func:`lidarslam.io._ros1.decode_laserscan`,
:func:`~lidarslam.io._ros1.decode_odometry`), the others with the backend's
deserializer; both give the same values.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from lidarslam.io._ros1 import LASERSCAN_MD5, ODOMETRY_MD5, decode_laserscan, decode_odometry
from lidarslam.io.rosbag.backends import _Backend
from lidarslam.types import Scan

SCAN_TYPE = "sensor_msgs/msg/LaserScan"
ODOMETRY_TYPE = "nav_msgs/msg/Odometry"

Pose2 = tuple[float, float, float]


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
