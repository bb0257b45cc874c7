"""What `lidarslam run` reads: the input (a bag, a CARMEN log or a `simulate` folder)
with its ground truth and laser offset, from the command line's options, checked."""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from lidarslam.errors import InputError


def _stderr(text: str) -> None:
    print(text, file=sys.stderr)


@dataclasses.dataclass
class Input:
    """What `run` tracks: the scans, the ground truth (or None), where they came from, the laser's offset."""

    scans: Any  # a list, or a re-iterable bag reader
    ground_truth: Any
    source: str
    laser_offset: tuple[float, float, float]
    count: int


def parse_offset(text: str | None, option: str = "--laser-offset") -> tuple[float, float, float] | None:
    if text is None:
        return None
    try:
        x, y, yaw = (float(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"{option} must be x,y,yaw (metres, metres, radians), got {text!r}") from None
    if not all(math.isfinite(v) for v in (x, y, yaw)):
        raise InputError(f"{option} must be finite, got {text!r}")
    return (x, y, yaw)


def _angle_conventions() -> dict[str, tuple[str, ...]]:
    """Each input kind's beam-angle conventions, its default first (the readers' own)."""
    from lidarslam.io.carmen import ANGLE_CONVENTIONS
    from lidarslam.io.rosbag import BAG_ANGLE_CONVENTIONS

    return {"bag": BAG_ANGLE_CONVENTIONS, "CARMEN log": ANGLE_CONVENTIONS}


def _angle_convention(kind: str, given: str | None, path: Path) -> str:
    """The beam-angle convention for an input of ``kind`` (its first is the default)."""
    known = _angle_conventions()[kind]
    if given is None:
        return known[0]
    if given not in known:
        raise InputError(f"--angle-convention {given!r} does not apply to a {kind} (choose {' or '.join(known)})", path)
    return given


def load_input(
    path: Path,
    topic: str | None = None,
    laser_offset: str | None = None,
    odometry: bool = False,
    angle_convention: str | None = None,
    skipped: Any = None,
    note: Callable[[str], None] = _stderr,
) -> Input:
    """The scans of INPUT, its ground truth (or None), and the laser's mounting offset.
    With ``odometry`` the scans carry the log's odometry (an error if it has none).
    ``skipped`` (a lidarslam.io.skipped.Skipped) counts a CARMEN log's unreadable lines;
    ``note`` says what the user may want to know (a bag that looks converted from CARMEN)."""
    from lidarslam.io import read_bag, read_carmen, read_tum

    if not path.exists():
        raise InputError("no such file or folder", path)
    offset = parse_offset(laser_offset)
    is_ros2 = path.is_dir() and (path / "metadata.yaml").exists()
    if path.suffix.lower() in (".bag", ".db3", ".mcap") or is_ros2:
        convention = _angle_convention("bag", angle_convention, path)
        bag = read_bag(path, topic=topic, odometry=odometry, angle_convention=convention)
        if odometry and bag.info.odometry_topic is None:
            raise InputError("--odometry: the bag has no nav_msgs/Odometry topic", path)
        if offset is None:
            offset = bag.info.laser_offset or (0.0, 0.0, 0.0)
        if angle_convention is None and bag.info.spread_like_a_converted_carmen_log:
            n, _, inc = bag.info.first_layout or (0, 0.0, 0.0)
            note(
                f"note: {path.name}'s scans have {n} beams {math.degrees(inc):.4f} deg apart; if the bag was converted from "
                f"a CARMEN log (read at {180 / n:g} deg steps by CARMEN), --angle-convention carmen reads it that way"
            )
        return Input(bag, None, str(path), offset, len(bag))
    if topic is not None:
        raise InputError("--topic applies to bags only (a CARMEN log has one laser stream per message type)", path)
    gt = None
    if path.is_dir():
        log = path / "scans.log"
        if not log.exists():
            raise InputError("folder has no scans.log (expected a `lidarslam simulate` output folder or a ROS2 bag)", path)
        if (path / "ground_truth.tum").exists():
            gt = read_tum(path / "ground_truth.tum")
        path = log
    scans = list(read_carmen(path, angle_convention=_angle_convention("CARMEN log", angle_convention, path), skipped=skipped))
    if odometry and not any(s.odometry is not None for s in scans):
        raise InputError("--odometry: the log has no odometry", path)
    return Input(scans, gt, str(path), offset or (0.0, 0.0, 0.0), len(scans))


def check_returns(result: Any, source: str) -> None:
    """A log whose every scan is empty has nothing to track or map: an error, not an
    identity trajectory."""
    n = len(result.trajectory)
    if n and result.empty_scans == n:
        raise InputError(
            f"none of the {n} scans has a return within range (all NaN, 0, at or beyond range_max, or no beams)", source
        )
