"""Iterating a bag's scans: :class:`BagScans`, in sensor order, with odometry and an angle convention.

Streams the scan topic (and the odometry topic) in bag order, attaches to each
scan the latest odometry stamped at or before it (:class:`_OdometryMatcher`),
puts ROS1 scans back in ``header.seq`` order through a bounded buffer
(:func:`_in_sequence`) and, with ``angle_convention="carmen"``, gives 180/360-beam
scans CARMEN's beam spacing (:func:`_carmen_angles`).
"""

from __future__ import annotations

import bisect
import heapq
import math
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

from lidarslam.errors import InputError
from lidarslam.io.carmen import CARMEN_INCREMENTS
from lidarslam.io.rosbag.backends import _Backend, _data_error, _open, _WalkerBackend
from lidarslam.io.rosbag.info import BagInfo
from lidarslam.io.rosbag.messages import Pose2, _odometry_decoder, _scan_decoder
from lidarslam.types import Scan

REORDER_WINDOW = 64  # scans: the farthest a scan may sit from its sequence position and be put back
MAX_PENDING = 1000  # scans held back at most while waiting for the odometry that follows them
BAG_ANGLE_CONVENTIONS = ("message", "carmen")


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


def _checked(decode: Callable[[Any], tuple[int, str, Scan]], info: BagInfo) -> Callable[[Any], tuple[int, str, Scan]]:
    """``decode``, refusing a scan whose beam angles cannot be meant: a non-finite
    ``angle_min`` or ``angle_increment``, or an increment of 0 (every beam the same way)."""
    count = 0

    def check(raw: Any) -> tuple[int, str, Scan]:
        nonlocal count
        count += 1
        out = decode(raw)
        scan = out[2]
        inc, amin = scan.angle_increment, scan.angle_min
        if not (math.isfinite(inc) and math.isfinite(amin)) or (inc == 0.0 and len(scan.ranges) > 1):
            raise InputError(
                f"{info.scan_topic}: message {count} has angle_min {amin!r} and angle_increment {inc!r} "
                "(the beams' directions must be finite and distinct)",
                info.path,
            )
        return out

    return check


def _stream_stamped(b: _Backend, info: BagInfo) -> Iterator[Scan]:
    """The scans in the bag's (time) order, with their odometry."""
    scan_topic, odom_topic = info.scan_topic, info.odometry_topic
    decode = _checked(_scan_decoder(b, scan_topic), info)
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
