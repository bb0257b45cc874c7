"""Localization on a saved map: ``lidarslam localize --map map.yaml INPUT`` and
:class:`Localizer`, the robot tracked on a fixed map_server map (ours or any other)
and found on it where its pose is not known.

The core's ``localization.rs`` does the work: the SLAM's own tracking against the map,
and a global search (branch and bound over the whole map at every heading) for the
first scan when no initial pose is given and again whenever the tracking is lost.
The map's occupied cells (occupancy above ``occupied_thresh``) are what scans are
matched against, each at its cell's centre: a map of 5 cm cells places walls to within
2.5 cm, which bounds what localization can reach.
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from lidarslam import _core
from lidarslam.config import Config, as_config
from lidarslam.errors import InputError
from lidarslam.io.mapfile import OCCUPIED_THRESH, _parse_yaml
from lidarslam.occupancy_map import OccupancyMap
from lidarslam.pipeline import slam_ranges, to_base
from lidarslam.scan_input import checked_points, checked_pose, scan_returns
from lidarslam.types import Scan, Trajectory


def read_map(yaml_path: str | os.PathLike[str]) -> tuple[OccupancyMap, np.ndarray]:
    """A map_server map, and the centres of its occupied cells (map frame, (N, 2)):
    those whose occupancy exceeds the YAML's ``occupied_thresh`` (0.65 by default)."""
    yml = Path(yaml_path)
    occupancy = OccupancyMap.load(yml)
    meta = _parse_yaml(yml)
    try:
        threshold = float(meta.get("occupied_thresh", OCCUPIED_THRESH))
        origin = meta["origin"].strip("[]").split(",")
        yaw = float(origin[2]) if len(origin) >= 3 else 0.0
    except ValueError:
        raise InputError("map YAML: occupied_thresh or the origin's yaw is not a number", yml) from None
    if not (math.isfinite(occupancy.cell_m) and occupancy.cell_m > 0 and all(math.isfinite(v) for v in (*occupancy.origin, yaw))):
        raise InputError("map YAML: resolution must be > 0, origin finite", yml)
    if yaw != 0.0:
        raise InputError(f"map YAML: an origin turned by {yaw} rad is not supported (only 0, as mapping tools write)", yml)
    points = occupancy.occupied_points(threshold)
    if len(points) < 3:
        raise InputError(f"the map has {len(points)} occupied cells (above occupied_thresh {threshold}): nothing to match", yml)
    return occupancy, points


@dataclass(frozen=True)
class Localized:
    """One scan's result: the base's pose on the map, the match's score (the fraction
    of returns on the map's surfaces), whether the pose is known (``localized``), and
    whether the global search found it at this scan (``found``)."""

    pose: np.ndarray
    score: float
    localized: bool
    found: bool


class Localizer:
    """A robot tracked on a fixed map, a scan at a time.

    ``map``: a map_server YAML's path (or an :class:`OccupancyMap`). ``config`` and the
    keywords override ``[slam]`` as for :class:`lidarslam.Slam` (the frontend's options
    are the tracking's). ``initial_pose`` (x, y, theta on the map), if known; without
    it the first scan is searched for over the whole map at every heading.
    """

    def __init__(
        self,
        map: str | os.PathLike[str] | OccupancyMap,
        config: Config | Mapping[str, Any] | str | os.PathLike[str] | None = None,
        *,
        laser_offset: tuple[float, float, float] = (0.0, 0.0, 0.0),
        initial_pose: tuple[float, float, float] | None = None,
        **slam: Any,
    ) -> None:
        self.config = as_config(config, **slam)
        if isinstance(map, OccupancyMap):
            self.map = map
            points = map.occupied_points()
        else:
            self.map, points = read_map(map)
        self.laser_offset = checked_pose(laser_offset, "laser_offset")
        self._core = _core.Localizer(points, self.config.slam)
        self._initial = None if initial_pose is None else checked_pose(initial_pose, "initial_pose")
        self._max_range = slam_ranges(self.config)[0]
        self._stamps: list[float] = []
        self._poses: list[tuple[float, float, float]] = []
        self._localized: list[bool] = []

    def add_scan(
        self,
        ranges: npt.ArrayLike,
        angle_min: float,
        angle_increment: float,
        stamp: float,
        *,
        range_min: float = 0.0,
        range_max: float = math.inf,
    ) -> Localized:
        """Localizes one scan (arguments as :meth:`lidarslam.Slam.add_scan`)."""
        return self.add_points(scan_returns(ranges, angle_min, angle_increment, stamp, range_min, range_max), stamp)

    def add(self, scan: Scan) -> Localized:
        """:meth:`add_scan` of a :class:`~lidarslam.Scan`."""
        return self.add_points(scan.points(), scan.timestamp)

    def add_points(self, points: npt.ArrayLike, stamp: float) -> Localized:
        """:meth:`add_scan` of the returns as points ((N, 2), laser frame)."""
        p = checked_points(points, stamp)
        if self._initial is not None:
            self._core.set_pose(float(stamp), self._initial)
            self._initial = None
        x, y, th, score, localized, found = self._core.add_scan(float(stamp), to_base(p, self.laser_offset, self._max_range))
        self._stamps.append(float(stamp))
        self._poses.append((x, y, th))
        self._localized.append(bool(localized))
        return Localized(np.array([x, y, th]), float(score), bool(localized), bool(found))

    def trajectory(self) -> Trajectory:
        """Every scan's base pose on the map, in the order added (an unlocalized scan's
        is the last known pose)."""
        return Trajectory(np.array(self._stamps), np.array(self._poses).reshape(-1, 3))

    @property
    def localized(self) -> np.ndarray:
        """(N,) bool: which scans' poses were known."""
        return np.array(self._localized, dtype=bool)

    @property
    def stats(self) -> dict[str, int]:
        """scans, global_searches, found (searches that found the robot), lost (times
        the tracking was lost), unlocalized (scans whose pose was not known)."""
        return dict(self._core.stats())


@dataclass
class LocalizeRun:
    """What :func:`localize` gives: the trajectory on the map, which scans were
    localized, the counters, the seconds each scan took, and ``metrics`` (the
    ``metrics.json`` written with ``out``)."""

    trajectory: Trajectory
    localized: np.ndarray
    stats: dict[str, int]
    seconds_per_scan: np.ndarray
    metrics: dict[str, Any]


def localize(
    path: str | os.PathLike[str],
    map: str | os.PathLike[str],
    config: Config | Mapping[str, Any] | str | os.PathLike[str] | None = None,
    *,
    out: str | os.PathLike[str] | None = None,
    initial_pose: tuple[float, float, float] | None = None,
    topic: str | None = None,
    laser_offset: tuple[float, float, float] | None = None,
    progress: Any = None,
    out_option: str = "out",
    **slam: Any,
) -> LocalizeRun:
    """``lidarslam localize``: a log (as :func:`lidarslam.read` reads it) localized on
    the map at ``map``; with ``out``, the files written there (trajectory.tum,
    map.yaml/.pgm (the map localized on), map.png (it, with the trajectory),
    metrics.json). ``progress(done, total)`` is called after each scan."""
    from lidarslam import metrics as metric
    from lidarslam.logs import read

    from lidarslam.output_folder import RUN_FILES, output_folder

    # The output folder is checked before any work.
    target = output_folder(Path(out), "localize", RUN_FILES, option=out_option) if out is not None else None
    with target if target is not None else contextlib.nullcontext() as folder:
        log = read(path, topic=topic, laser_offset=laser_offset)
        loc = Localizer(map, config, laser_offset=log.laser_offset, initial_pose=initial_pose, **slam)
        seconds: list[float] = []
        start = time.perf_counter()
        for k, scan in enumerate(log):
            t0 = time.perf_counter()
            loc.add(scan)
            seconds.append(time.perf_counter() - t0)
            if progress is not None:
                progress(k + 1, len(log))
        wall = time.perf_counter() - start
        if not seconds:
            raise InputError("no scans to localize", log.source)
        traj, stats = loc.trajectory(), loc.stats
        m: dict[str, Any] = {
            "input": log.source,
            "map": str(map),
            "scans": len(traj),
            "localized_scans": int(loc.localized.sum()),
            "wall_seconds": wall,
            **metric.timing_stats(np.array(seconds)),
            "laser_offset": [float(v) for v in log.laser_offset],
            "localization": stats,
            "warnings": [],
        }
        if stats["unlocalized"]:
            m["warnings"].append(
                f"{stats['unlocalized']} of {len(traj)} scans were not localized (the global search found no place on "
                "the map that explains them): their poses are the last known one"
            )
        if log.ground_truth is not None:
            m.update(metric.evaluate(traj, log.ground_truth, max_dt=loc.config.run.max_dt))
        if folder is not None:
            _write(folder, loc, traj, m)
    return LocalizeRun(traj, loc.localized, stats, np.array(seconds), m)


def _write(folder: Path, loc: Localizer, traj: Trajectory, m: dict[str, Any]) -> None:
    from lidarslam.io import write_map_pixels, write_tum
    from lidarslam.outputs import EST_COLOR, _strictly_timed, peak_memory_mb, write_json
    from lidarslam.plot import render_map_pixels_png

    ordered, comments, notes = _strictly_timed(traj)
    m["warnings"].extend(notes)
    x, y, yaw = loc.laser_offset
    frame = (
        f"frame: the robot base's poses (the laser at x={x} y={y} yaw={yaw} on it) in the frame of the map "
        "localized on (map.yaml)"
    )
    write_tum(folder / "trajectory.tum", ordered, comments=(frame, *comments))
    occupancy = loc.map
    write_map_pixels(folder / "map.pgm", folder / "map.yaml", occupancy.pixels, occupancy.cell_m, occupancy.origin)
    drawn = [(traj.poses[:, :2], EST_COLOR, "estimate")]
    render_map_pixels_png(folder / "map.png", occupancy.pixels, occupancy.cell_m, occupancy.origin, drawn)
    m["peak_memory_mb"] = peak_memory_mb()
    write_json(folder / "metrics.json", m)
