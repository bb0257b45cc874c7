"""CARMEN log files (``.log``, ``.clf``, optionally ``.gz``): laser scans and their poses.

Laser messages read (one line each, whitespace separated, ranges in metres):

- ``FLASER n r1..rn x y th odom_x odom_y odom_th ipc_ts host logger_ts``
  The beam angles are not in the message. They start at -90 deg with a step of
  1 deg for n = 181 and 0.5 deg for n = 361. For other n the ``angle_convention``
  decides: ``"carmen"`` (CARMEN's own assumption of 1 deg / 0.5 deg steps: pi/180
  for n in 180..181, pi/360 for n in 360..361, else pi/(n-1)) or ``"uniform"``
  (pi/(n-1), exactly -90..+90 deg). A ``# lidarslam FLASER angle_min=...
  angle_increment=... range_max=...`` comment, as :func:`write_carmen` writes it,
  sets the exact layout of the FLASER lines that follow it.
- ``RAWLASER1..4 laser_type start_angle fov angular_res max_range accuracy
  remission_mode n r1..rn nrem rem1..remk ipc_ts host logger_ts``
- ``ROBOTLASER1`` as RAWLASER, then after the remissions ``laser_x laser_y laser_th
  robot_x robot_y robot_th tv rv forward_safety side_safety turn_axis ipc_ts host
  logger_ts``.

Everything else (ODOM, PARAM, NEFF, TRUEPOS, RLASER, comments, blank lines) is
skipped. A line that cannot be a CARMEN message at all (its first field is not an
upper-case message name, or it holds NUL or other control bytes: a corrupt or
truncated log) is skipped too but counted (:class:`~lidarslam.io.skipped.Skipped`),
or refused with ``strict``. ``Scan.timestamp`` is the ipc timestamp (third-from-last field). Ranges may
be ``nan`` (no return). A log carries one laser stream: by default the type of the
first laser message in the file is yielded and other laser message types are only
checked (logs often hold the same laser as both ROBOTLASER1 and RAWLASER1, and
RAWLASER2 is usually a rear laser).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import numpy as np

from lidarslam.errors import InputError
from lidarslam.io._files import PathLike, atomic_write, check_readable, iter_lines
from lidarslam.io.skipped import Skipped
from lidarslam.types import Scan, Trajectory

LASER_MESSAGES = ("FLASER", "ROBOTLASER1", "RAWLASER1", "RAWLASER2", "RAWLASER3", "RAWLASER4")
ANGLE_CONVENTIONS = ("carmen", "uniform")
# The beam counts CARMEN has a step for (1 deg or 0.5 deg), and the step.
CARMEN_INCREMENTS = {180: math.pi / 180.0, 181: math.pi / 180.0, 360: math.pi / 360.0, 361: math.pi / 360.0}
HEADER_PREFIX = "# lidarslam FLASER"
HOST = "lidarslam"
MESSAGE_NAME = re.compile(r"[A-Z][A-Z0-9_]*")
CONTROL = re.compile(r"[\x00-\x08\x0b-\x1f\x7f]")


@dataclass
class _Layout:
    """FLASER beam layout stated by a ``# lidarslam FLASER`` header."""

    angle_min: float
    angle_increment: float
    range_max: float
    range_min: float = 0.0


@dataclass
class _Message:
    name: str
    scan: Scan
    pose: tuple[float, float, float] | None  # FLASER x y th / ROBOTLASER1 laser pose


def flaser_angles(n: int, angle_convention: str = "carmen") -> tuple[float, float]:
    """``(angle_min, angle_increment)`` of a FLASER line with ``n`` beams."""
    if angle_convention not in ANGLE_CONVENTIONS:
        raise ValueError(
            f"angle_convention must be one of {ANGLE_CONVENTIONS}, got {angle_convention!r}"
        )
    if n < 2:
        inc = math.pi / 180.0
    elif angle_convention == "carmen" and n in CARMEN_INCREMENTS:
        inc = CARMEN_INCREMENTS[n]
    else:
        inc = math.pi / (n - 1)
    return -math.pi / 2.0, inc


class _LineParser:
    """Parses the fields of one laser line; errors name the file and line."""

    def __init__(self, path: PathLike, lineno: int, fields: list[str]):
        self.path, self.lineno, self.fields = path, lineno, fields
        self.name = fields[0]

    def fail(self, reason: str) -> InputError:
        return InputError(reason, self.path, self.lineno)

    def need(self, count: int, what: str) -> None:
        if len(self.fields) < count:
            raise self.fail(f"{self.name} line ends early: {len(self.fields)} fields, no {what}")

    def num(self, i: int, what: str) -> float:
        try:
            v = float(self.fields[i])
        except ValueError:
            raise self.fail(f"{what} is not a number: {self.fields[i]!r}") from None
        if not math.isfinite(v):
            raise self.fail(f"{what} is not finite: {self.fields[i]!r}")
        return v

    def count(self, i: int, what: str) -> int:
        v = self.num(i, what)
        if v < 0 or v != int(v):
            raise self.fail(f"{what} must be a non-negative integer, got {self.fields[i]!r}")
        return int(v)

    def ranges(self, start: int, n: int) -> np.ndarray:
        tokens = self.fields[start : start + n]
        try:
            return np.array([float(t) for t in tokens], dtype=np.float64)
        except ValueError:
            for k, t in enumerate(tokens):
                try:
                    float(t)
                except ValueError:
                    raise self.fail(f"range {k + 1} is not a number: {t!r}") from None
            raise  # pragma: no cover

    def pose(self, i: int, what: str) -> tuple[float, float, float]:
        return (self.num(i, what + " x"), self.num(i + 1, what + " y"), self.num(i + 2, what + " theta"))

    def expect_total(self, total: int, how: str) -> None:
        if len(self.fields) != total:
            raise self.fail(f"{how} but the line has {len(self.fields)} fields (expected {total})")


def _parse_flaser(
    p: _LineParser, angle_convention: str, max_range: float | None, layout: _Layout | None
) -> _Message:
    p.need(2, "beam count")
    n = p.count(1, "FLASER beam count")
    p.expect_total(n + 11, f"FLASER says {n} ranges")
    ranges = p.ranges(2, n)
    pose = p.pose(2 + n, "pose")
    odom = p.pose(5 + n, "odometry")
    ts = p.num(8 + n, "ipc timestamp")
    if layout is not None:
        amin, inc, rmax, rmin = (
            layout.angle_min,
            layout.angle_increment,
            layout.range_max,
            layout.range_min,
        )
    else:
        amin, inc = flaser_angles(n, angle_convention)
        rmax = math.inf if max_range is None else float(max_range)
        rmin = 0.0
    scan = Scan(ts, ranges, amin, inc, range_min=rmin, range_max=rmax, odometry=odom)
    return _Message("FLASER", scan, pose)


def _parse_raw_or_robot(p: _LineParser) -> _Message:
    robot = p.name == "ROBOTLASER1"
    p.need(9, "beam count")
    start = p.num(2, "start angle")
    fov = p.num(3, "field of view")
    res = p.num(4, "angular resolution")
    rmax = p.num(5, "maximum range")
    n = p.count(8, "beam count")
    p.need(10 + n, "remission count")
    nrem = p.count(9 + n, "remission count")
    tail = 11 + 3 if robot else 3
    p.expect_total(10 + n + nrem + tail, f"{p.name} says {n} ranges and {nrem} remissions")
    if res == 0.0 and n > 1:
        if fov == 0.0:
            raise p.fail("angular resolution and field of view are both 0")
        res = fov / (n - 1)
    if res == 0.0 and n == 1 and fov == 0.0:
        res = math.pi / 180.0  # one beam: its step is never used
    if res == 0.0:
        raise p.fail("angular resolution is 0 (every beam would point the same way)")
    ranges = p.ranges(9, n)
    k = 10 + n + nrem
    laser_pose = robot_pose = None
    if robot:
        laser_pose = p.pose(k, "laser pose")
        robot_pose = p.pose(k + 3, "robot pose")
        k += 11
    ts = p.num(k, "ipc timestamp")
    scan = Scan(ts, ranges, start, res, range_min=0.0, range_max=rmax, odometry=robot_pose)
    return _Message(p.name, scan, laser_pose)


def _parse_header(path: PathLike, lineno: int, text: str) -> _Layout:
    values: dict[str, float] = {}
    for item in text[len(HEADER_PREFIX) :].split():
        key, sep, val = item.partition("=")
        if not sep:
            raise InputError(f"lidarslam header: expected key=value, got {item!r}", path, lineno)
        try:
            values[key] = float(val)
        except ValueError:
            raise InputError(f"lidarslam header: {key} is not a number: {val!r}", path, lineno) from None
    missing = [k for k in ("angle_min", "angle_increment", "range_max") if k not in values]
    if missing:
        raise InputError(f"lidarslam header lacks {', '.join(missing)}", path, lineno)
    if not (math.isfinite(values["angle_min"]) and math.isfinite(values["angle_increment"])):
        raise InputError("lidarslam header: angles must be finite", path, lineno)
    if values["angle_increment"] == 0.0:
        raise InputError("lidarslam header: angle_increment is 0 (every beam would point the same way)", path, lineno)
    return _Layout(
        values["angle_min"],
        values["angle_increment"],
        values["range_max"],
        values.get("range_min", 0.0),
    )


def _messages(
    path: PathLike,
    angle_convention: str,
    max_range: float | None,
    message: str | None,
    skipped: Skipped | None = None,
) -> Iterator[_Message]:
    layout: _Layout | None = None
    chosen = message
    found = False
    skipped = skipped if skipped is not None else Skipped()
    for lineno, line in iter_lines(path):
        if line.startswith("#"):
            if line.startswith(HEADER_PREFIX):
                layout = _parse_header(path, lineno, line)
            continue
        if CONTROL.search(line):
            skipped.skip(path, lineno, "the line holds NUL or other control bytes")
            continue
        fields = line.split()
        if not fields:
            continue
        if fields[0] not in LASER_MESSAGES:
            if not MESSAGE_NAME.fullmatch(fields[0]):
                skipped.skip(path, lineno, f"not a CARMEN message: {fields[0][:20]!r}")
            continue
        p = _LineParser(path, lineno, fields)
        if p.name == "FLASER":
            msg = _parse_flaser(p, angle_convention, max_range, layout)
        else:
            msg = _parse_raw_or_robot(p)
        if chosen is None:
            chosen = msg.name
        if msg.name == chosen:
            found = True
            yield msg
    if not found:
        what = "laser messages" if message is None else f"{message} messages"
        raise InputError(f"no {what} in the log", path)


def _check_args(path: PathLike, angle_convention: str, message: str | None) -> None:
    check_readable(path)
    if angle_convention not in ANGLE_CONVENTIONS:
        raise InputError(
            f"angle convention must be one of {', '.join(ANGLE_CONVENTIONS)}, got {angle_convention!r}"
        )
    if message is not None and message not in LASER_MESSAGES:
        raise InputError(f"unknown laser message {message!r}; one of {', '.join(LASER_MESSAGES)}")


def read_carmen(
    path: PathLike,
    *,
    angle_convention: str = "carmen",
    max_range: float | None = None,
    message: str | None = None,
    skipped: Skipped | None = None,
) -> Iterator[Scan]:
    """Stream the scans of a CARMEN log.

    ``max_range`` is the range_max of FLASER scans, which the message does not state
    (None = infinity); RAWLASER/ROBOTLASER1 scans use their own maximum range and a
    lidarslam header's range_max wins over ``max_range``. ``message`` selects the
    laser message type (default: the type of the first laser message in the log).
    ``skipped`` counts the unreadable lines (or, if strict, refuses the first).
    The file and arguments are checked at once; a malformed laser line raises
    InputError (file and line) when the iteration reaches it, and so does a log
    without any selected laser message, at its end.
    """
    _check_args(path, angle_convention, message)
    return (m.scan for m in _messages(path, angle_convention, max_range, message, skipped))


def read_carmen_poses(path: PathLike, *, message: str | None = None) -> Trajectory:
    """The poses stored in the laser lines, timestamped with their ipc timestamps.

    FLASER: the pose fields ``x y th`` (the corrected pose in the ``*-corrected``
    logs); ROBOTLASER1: the laser pose. RAWLASER lines carry no pose (InputError).
    """
    _check_args(path, "carmen", message)
    stamps: list[float] = []
    poses: list[tuple[float, float, float]] = []
    for m in _messages(path, "carmen", None, message):
        if m.pose is None:
            raise InputError(f"{m.name} messages carry no pose", path)
        stamps.append(m.scan.timestamp)
        poses.append(m.pose)
    return Trajectory(np.array(stamps), np.array(poses).reshape(-1, 3))


def _header_line(scan: Scan) -> str:
    line = (
        f"{HEADER_PREFIX} angle_min={float(scan.angle_min)!r} "
        f"angle_increment={float(scan.angle_increment)!r} range_max={float(scan.range_max)!r}"
    )
    if scan.range_min != 0.0:
        line += f" range_min={float(scan.range_min)!r}"
    return line


def _pose_text(p: Iterable[float]) -> str:
    x, y, th = (float(v) for v in p)
    return f"{x:.6f} {y:.6f} {th:.6f}"


def write_carmen(
    path: PathLike,
    scans: Iterable[Scan],
    poses: np.ndarray | Trajectory | None = None,
) -> None:
    """Write scans as FLASER lines, atomically (gzip-compressed if the name ends in .gz).

    The pose fields hold ``poses[i]`` if given, else the scan's odometry, else zeros;
    the odometry fields hold the scan's odometry, else the same pose. The ipc and
    logger timestamps are the scan's timestamp (6 decimals), the host ``lidarslam``,
    ranges have 4 decimals. A ``# lidarslam FLASER ...`` header precedes the first
    scan and every change of beam layout, so :func:`read_carmen` restores it exactly.
    Scans are consumed lazily. Raises ValueError for no scans or a pose count mismatch.
    """
    pose_arr = None
    if poses is not None:
        pose_arr = poses.poses if isinstance(poses, Trajectory) else np.asarray(poses, dtype=np.float64)
        pose_arr = pose_arr.reshape(-1, 3)
    with atomic_write(path) as f:
        f.write("# CARMEN log written by lidarslam\n")
        f.write(
            "# FLASER num_readings [range_readings] x y theta odom_x odom_y odom_theta "
            "ipc_timestamp ipc_hostname logger_timestamp\n"
        )
        last_header = None
        count = 0
        for i, scan in enumerate(scans):
            header = _header_line(scan)
            if header != last_header:
                f.write(header + "\n")
                last_header = header
            ranges = np.asarray(scan.ranges, dtype=np.float64).reshape(-1)
            if pose_arr is not None:
                if i >= len(pose_arr):
                    raise ValueError(f"more scans than poses ({len(pose_arr)})")
                pose: Iterable[float] = pose_arr[i]
            elif scan.odometry is not None:
                pose = scan.odometry
            else:
                pose = (0.0, 0.0, 0.0)
            odom = scan.odometry if scan.odometry is not None else pose
            ts = f"{float(scan.timestamp):.6f}"
            body = " ".join(f"{r:.4f}" for r in ranges.tolist())
            sep = " " if len(ranges) else ""
            f.write(
                f"FLASER {len(ranges)}{sep}{body} {_pose_text(pose)} {_pose_text(odom)} "
                f"{ts} {HOST} {ts}\n"
            )
            count += 1
        if count == 0:
            raise ValueError("no scans to write")
        if pose_arr is not None and count != len(pose_arr):
            raise ValueError(f"{count} scans but {len(pose_arr)} poses")
