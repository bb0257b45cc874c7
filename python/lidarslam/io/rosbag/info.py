"""What a bag holds: :class:`BagInfo`, read from its index plus a few messages.

Picks the scan topic and the odometry topic (by type, or by the name asked for),
decodes the first and last scan (stamps, laser frame, first beam layout) and the
first odometry message (the robot's base frame), and asks :mod:`.tf` for the
laser's offset in that frame (:func:`bag_info`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from lidarslam.errors import InputError
from lidarslam.io._files import PathLike
from lidarslam.io.rosbag.backends import Topic, _Backend, _data_error, _open
from lidarslam.io.rosbag.messages import ODOMETRY_TYPE, SCAN_TYPE, Pose2, _odometry_decoder, _scan_decoder
from lidarslam.io.rosbag.tf import _laser_offset, _static_transforms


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
            f"several {SCAN_TYPE} topics ({', '.join(candidates)}); choose one with --topic (read_bag: topic=)", path
        )
    return candidates[0]


def _odometry_topic(topics: dict[str, Topic], topic: str | None, path: Path) -> str | None:
    if topic is not None:
        return _pick(topics, topic, ODOMETRY_TYPE, path)
    candidates = _typed(topics, ODOMETRY_TYPE)
    if len(candidates) == 1:
        return candidates[0]
    return "/odom" if "/odom" in candidates else None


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
