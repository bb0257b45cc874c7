"""ROS bags: laser scans, odometry and the laser mounting offset, without ROS.

Reads ROS1 ``.bag`` files and ROS2 bags (a folder with ``metadata.yaml``, or a
bare ``.db3`` / ``.mcap`` file) with the pure-Python ``rosbags`` package
(a dependency of the plain install). Message types are registered from the bag's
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
  streaming is kept). ROS 2 headers have no ``seq``: their scans come in the order
  the recorder logged them (the bag's log time), whatever their header stamps say. A
  ROS 2 copy of a ROS1 bag keeps the stamp order and loses ``seq``, so a shuffle like
  Intel's stays, and nothing in the copy can undo it (BENCHMARKS.md, "Scans out of
  order"). Timestamps are not changed, so they need not increase (`run` warns when they go
  backwards, and writes trajectory.tum in stamp order).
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

This package: the public API is here (:func:`read_bag`, :func:`bag_info`,
:class:`BagScans`, :class:`BagInfo`, :class:`Topic` and the constants);
:mod:`.backends` opens a bag (rosbags or the ROS1 record walker), :mod:`.messages`
decodes one LaserScan or Odometry message, :mod:`.tf` finds the laser offset in
``/tf_static``, :mod:`.info` gathers the :class:`BagInfo`, and :mod:`.stream`
iterates the scans (odometry, sequence order, angle convention).
"""

from __future__ import annotations

from dataclasses import replace

from lidarslam.errors import InputError
from lidarslam.io._files import PathLike
from lidarslam.io.rosbag.backends import Topic
from lidarslam.io.rosbag.info import BagInfo, bag_info
from lidarslam.io.rosbag.messages import ODOMETRY_TYPE, SCAN_TYPE, Pose2
from lidarslam.io.rosbag.stream import (
    BAG_ANGLE_CONVENTIONS,
    MAX_PENDING,
    REORDER_WINDOW,
    BagScans,
    _check_angle_convention,
)
from lidarslam.io.rosbag.tf import BASE_FRAMES, TF_STATIC_TOPIC, TF_TYPE

__all__ = [
    "BAG_ANGLE_CONVENTIONS",
    "BASE_FRAMES",
    "MAX_PENDING",
    "ODOMETRY_TYPE",
    "REORDER_WINDOW",
    "SCAN_TYPE",
    "TF_STATIC_TOPIC",
    "TF_TYPE",
    "BagInfo",
    "BagScans",
    "Pose2",
    "Topic",
    "bag_info",
    "read_bag",
]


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
