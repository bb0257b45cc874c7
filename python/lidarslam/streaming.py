"""SLAM fed one scan at a time: from a live sensor, a ROS 2 callback, a generator.

>>> import numpy as np
>>> import lidarslam
>>> slam = lidarslam.Slam()
>>> angles = np.linspace(-np.pi, np.pi, 360, endpoint=False)
>>> ranges = 4.0 / np.maximum(np.abs(np.cos(angles)), np.abs(np.sin(angles)))  # a square room
>>> pose = slam.add_scan(ranges, angle_min=-np.pi, angle_increment=2 * np.pi / 360, stamp=0.0)
>>> pose.tolist()
[0.0, 0.0, 0.0]
>>> slam.finish()
>>> len(slam.trajectory())
1

The pipeline is the command line's (``lidarslam run``): the same scans and
configuration give the same trajectory, bit for bit, for any thread count.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from typing import Any

import numpy as np
import numpy.typing as npt

from lidarslam import _core
from lidarslam.config import Config, as_config
from lidarslam.errors import InputError
from lidarslam.io.g2o import with_node_stamps
from lidarslam.occupancy_map import OccupancyMap
from lidarslam.pipeline import build_map_pixels_from_points, map_range, slam_ranges, to_base
from lidarslam.saved_state import Resumed, write_state
from lidarslam.scan_input import checked_points, checked_pose, scan_returns
from lidarslam.saved_state import resume as resume_state
from lidarslam.types import Scan, Trajectory


class Slam:
    """Odometry-free 2D lidar SLAM, a scan at a time.

    ``config``: ``None`` (the defaults), a :class:`~lidarslam.config.Config`, a TOML
    file's path, or a mapping of its tables; keyword arguments override its ``[slam]``
    table, as ``lidarslam config`` lists it (``Slam(loop_closure={"enabled": False})``).
    ``laser_offset``: the laser's pose (x, y, yaw) on the robot; poses are the robot
    base's. ``keep_map``: keep each scan's returns for :meth:`map` (the command line
    does); without it the memory is the core's alone.

    Poses are (x, y, theta) in metres and radians, in the frame of the first scan's
    base. Bad input (a non-finite stamp or pose, a bad array) raises
    :class:`~lidarslam.errors.InputError` (or the core's, a ``ValueError`` too).
    """

    def __init__(
        self,
        config: Config | Mapping[str, Any] | str | os.PathLike[str] | None = None,
        *,
        laser_offset: tuple[float, float, float] = (0.0, 0.0, 0.0),
        keep_map: bool = True,
        **slam: Any,
    ) -> None:
        cfg = as_config(config, **slam)
        self._setup(cfg, _core.Slam(cfg.slam), laser_offset, keep_map, None)

    def _setup(self, cfg: Config, core: Any, laser_offset: Any, keep_map: bool, saved: Resumed | None) -> None:
        self.config = cfg
        self.laser_offset = checked_pose(laser_offset, "laser_offset")
        self._core = core
        self._saved = saved
        self._max_range = slam_ranges(cfg)[0]
        self._map_range = map_range(cfg, "slam")
        self._map_points: list[np.ndarray] | None = [] if keep_map else None
        self._added_since_finish = 0
        self._scans = saved.scans if saved is not None else 0
        self.empty_scans = 0  # scans added with no return within range (their pose is held)

    @classmethod
    def resume(
        cls,
        path: str | os.PathLike[str],
        config: Config | Mapping[str, Any] | str | os.PathLike[str] | None = None,
        *,
        laser_offset: tuple[float, float, float] = (0.0, 0.0, 0.0),
        keep_map: bool = True,
        **slam: Any,
    ) -> Slam:
        """The system :meth:`save_state` saved at ``path``, ready for a new log: its
        map, trajectory and pose graph, which the new scans extend (their loops close
        against the saved submaps; where the new log starts on the old map is found by
        loop closure, not assumed). The saved ``[slam]`` options are kept: ``config``'s
        must agree with them. A damaged, wrong or old file is an InputError naming it."""
        saved = resume_state(path, as_config(config, **slam))
        self = cls.__new__(cls)
        self._setup(saved.config, saved.core, laser_offset, keep_map, saved)
        return self

    def save_state(self, path: str | os.PathLike[str]) -> None:
        """Saves the system (written atomically) for :meth:`resume`, after :meth:`finish`
        (or :meth:`optimize`, to save mid-run): with loop-closure searches still
        running it is an InputError, since waiting for them would change the run."""
        try:
            state = self._core.save_state()
        except _core.InputError as e:
            raise InputError(str(e)) from None
        write_state(path, state)

    def __len__(self) -> int:
        """Scans added so far (with those of a saved system resumed)."""
        return self._scans

    def add_scan(
        self,
        ranges: npt.ArrayLike,
        angle_min: float,
        angle_increment: float,
        stamp: float,
        *,
        range_min: float = 0.0,
        range_max: float = math.inf,
        odometry: tuple[float, float, float] | None = None,
    ) -> np.ndarray:
        """Tracks one scan, as a ``sensor_msgs/LaserScan`` gives it: ``ranges[i]``
        (metres) along ``angle_min + i * angle_increment`` (radians, counter-clockwise,
        0 = the laser's forward axis), at ``stamp`` (seconds). A range that is not
        finite, is 0, below ``range_min`` or at or beyond ``range_max`` is no return.
        ``odometry`` (x, y, theta), if given, predicts the motion since the previous
        scan. Returns the base's pose estimate now, shape (3,); :meth:`trajectory`
        gives every scan's, corrected by the closures found since."""
        points = scan_returns(ranges, angle_min, angle_increment, stamp, range_min, range_max)
        return self.add_points(points, stamp, odometry=odometry)

    def add(self, scan: Scan, *, use_odometry: bool = False) -> np.ndarray:
        """:meth:`add_scan` of a :class:`~lidarslam.Scan`, what the readers give. Its
        ``odometry`` predicts the motion only with ``use_odometry`` (``run --odometry``):
        by default, as on the command line, the SLAM is odometry-free."""
        return self.add_points(scan.points(), scan.timestamp, odometry=scan.odometry if use_odometry else None)

    def add_points(
        self, points: npt.ArrayLike, stamp: float, *, odometry: tuple[float, float, float] | None = None
    ) -> np.ndarray:
        """:meth:`add_scan` of the returns already as points: (N, 2) metres in the
        laser's frame (no returns: an empty (0, 2) array; the pose is then held)."""
        p = checked_points(points, stamp)
        odo = None if odometry is None else checked_pose(odometry, "odometry")
        pts = to_base(p, self.laser_offset, self._max_range)
        pose = self._core.add_scan(float(stamp), pts, odo)
        self._scans += 1
        self._added_since_finish += 1
        self.empty_scans += len(pts) == 0
        if self._map_points is not None:
            self._map_points.append(to_base(p, self.laser_offset, self._map_range))
        return np.array(pose, dtype=np.float64)

    def optimize(self) -> None:
        """Optimizes the pose graph now with every loop closure found so far (waiting for
        the searches still running), so that :meth:`trajectory` and :meth:`map` are
        corrected before the log ends. Scans may follow."""
        self._core.optimize()

    def finish(self) -> None:
        """The final optimization, as at the end of ``lidarslam run``: the last node's
        loops are searched, the graph optimized, and closures that still disagree with
        it dropped. Call it after the last scan; again after more scans, if any follow."""
        if self._added_since_finish:
            self._core.finish()
            self._added_since_finish = 0

    def trajectory(self) -> Trajectory:
        """Every scan's base pose (N, 3) and stamp, in the order added, as the graph
        holds them now (after :meth:`finish`, the final ones)."""
        stamps, poses = self._core.trajectory()
        return Trajectory(stamps, poses)

    def map(self, cell_m: float | None = None) -> OccupancyMap:
        """The occupancy map of every scan at its pose now (``[map]`` options of the
        configuration; ``cell_m`` overrides its cell size). Needs ``keep_map``."""
        if self._map_points is None:
            raise InputError("map(): this Slam was made with keep_map=False")
        if not self._scans:
            raise InputError("map(): no scans yet")
        cfg = self.config.map
        if cell_m is not None:
            from dataclasses import replace

            if not (math.isfinite(cell_m) and cell_m > 0):
                raise InputError(f"cell_m must be a finite number > 0, got {cell_m!r}")
            cfg = replace(cfg, cell_m=float(cell_m))
        poses, points = self.trajectory().poses, list(self._map_points)
        if self._saved is not None:
            # The saved part, from its nodes' returns (see `saved_state`).
            old_poses, old_points = self._saved.map_input(self._map_range)
            poses, points = np.concatenate([old_poses, poses[self._saved.scans :]]), old_points + points
        pixels, origin = build_map_pixels_from_points(poses, points, cfg)
        return OccupancyMap(pixels, cfg.cell_m, (float(origin[0]), float(origin[1])))

    @property
    def stats(self) -> dict[str, float | int]:
        """What the system did: scans, nodes, submaps, loop searches and closures,
        optimizations, scans it was lost on, timings (``metrics.json``'s ``slam``)."""
        return dict(self._core.stats())

    def graph_g2o(self) -> str:
        """The pose graph in g2o format, each vertex followed by ``# STAMP id t``
        (``graph.g2o``; ``lidarslam optimize`` and g2o read it)."""
        return with_node_stamps(self._core.graph_g2o(), self._core.node_stamps())
