"""A whole log at once: :func:`read` its scans, or :func:`run` the SLAM over it, as
``lidarslam run`` does (the same trajectory, bit for bit), optionally writing the same
files.

>>> import lidarslam
>>> run = lidarslam.run("intel.bag", out="intel-out")         # doctest: +SKIP
>>> run.trajectory.poses[-1], run.stats["loop_closures"]     # doctest: +SKIP
>>> for scan in lidarslam.read("intel.bag"):                 # doctest: +SKIP
...     print(scan.timestamp, len(scan.ranges))
"""

from __future__ import annotations

import dataclasses
import os
import warnings
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

from lidarslam.config import Config, as_config
from lidarslam.errors import InputError
from lidarslam.occupancy_map import OccupancyMap
from lidarslam.types import Scan, Trajectory


@dataclasses.dataclass(frozen=True)
class Log:
    """A log's scans, read as you iterate (a bag is re-read by each pass), with what
    came with them: the laser's pose on the robot (the bag's ``tf_static``, or the one
    given), the ground truth of a ``lidarslam simulate`` folder, and the count of a
    CARMEN log's unreadable lines skipped."""

    source: str
    laser_offset: tuple[float, float, float]
    ground_truth: Trajectory | None
    scans: Any = dataclasses.field(repr=False)  # a list, or a re-iterable bag reader
    count: int = 0
    skipped_lines: int = 0

    def __iter__(self) -> Iterator[Scan]:
        return iter(self.scans)

    def __len__(self) -> int:
        return self.count


def read(
    path: str | os.PathLike[str],
    *,
    topic: str | None = None,
    laser_offset: tuple[float, float, float] | None = None,
    odometry: bool = False,
    angle_convention: str | None = None,
    strict: bool = False,
) -> Log:
    """The scans of a ROS 1 or ROS 2 bag, a CARMEN log (``.log``/``.clf``, optionally
    gzipped) or a ``lidarslam simulate`` folder, as ``lidarslam run`` reads them (its
    options of the same names). Bad input raises :class:`~lidarslam.errors.InputError`
    naming the file (and line); a bag's problems may surface as it is iterated."""
    from lidarslam.cli_input import load_input
    from lidarslam.io.skipped import Skipped
    from lidarslam.scan_input import checked_pose

    skipped = Skipped(strict=strict)
    note = lambda text: warnings.warn(text, stacklevel=4)  # noqa: E731 (the caller of read)
    inp = load_input(Path(path), topic, None, odometry, angle_convention, skipped, note=note)
    offset = inp.laser_offset if laser_offset is None else checked_pose(laser_offset, "laser_offset")
    return Log(inp.source, offset, inp.ground_truth, inp.scans, inp.count, skipped.count)


@dataclasses.dataclass
class LogRun:
    """What :func:`run` gives: the trajectory (one base pose per scan, in the order
    tracked), the map, the system's counters (``stats``), the pose graph (g2o text),
    and ``metrics`` (``metrics.json``'s contents, when ``out`` was written)."""

    log: Log
    trajectory: Trajectory
    map: OccupancyMap
    stats: dict[str, Any]
    graph_g2o: str
    wall_seconds: float
    metrics: dict[str, Any] | None = None


def run(
    path: str | os.PathLike[str],
    config: Config | Mapping[str, Any] | str | os.PathLike[str] | None = None,
    *,
    out: str | os.PathLike[str] | None = None,
    topic: str | None = None,
    laser_offset: tuple[float, float, float] | None = None,
    odometry: bool = False,
    angle_convention: str | None = None,
    strict: bool = False,
    progress: Callable[[int, int], None] | None = None,
    **slam: Any,
) -> LogRun:
    """``lidarslam run PATH``: the SLAM over a whole log. ``config`` and the keywords
    ``slam`` as for :class:`lidarslam.Slam` (``run(path, loop_closure={"enabled": False})``);
    the other options as the command line's. ``out``: also write the run's files
    (trajectory.tum, map.pgm/.yaml/.png, graph.g2o, metrics.json) into that folder, which
    is replaced only once every file is complete. ``progress(done, total)`` is called
    after each scan."""
    from lidarslam.cli_input import check_returns
    from lidarslam.pipeline import READ_AHEAD_SCANS, build_map_pixels_from_points, map_range, run_slam

    cfg = as_config(config, **slam)
    log = read(path, topic=topic, laser_offset=laser_offset, odometry=odometry, angle_convention=angle_convention, strict=strict)
    if progress is not None and not callable(progress):
        raise InputError(f"progress must be callable, got {type(progress).__name__}")
    total = log.count
    update = None if progress is None else (lambda k: progress(k, total))

    def track() -> tuple[Any, OccupancyMap]:
        result = run_slam(
            log.scans,
            cfg,
            laser_offset=log.laser_offset,
            progress=update,
            odometry=odometry,
            read_ahead_scans=READ_AHEAD_SCANS,
            map_range=map_range(cfg, "slam"),
        )
        check_returns(result, log.source)
        points, result.map_points, result.map_key = result.map_points, None, None
        pixels, origin = build_map_pixels_from_points(result.trajectory.poses, points, cfg.map)
        return result, OccupancyMap(pixels, cfg.map.cell_m, (float(origin[0]), float(origin[1])))

    written = None
    if out is None:
        result, occupancy = track()
    else:
        from lidarslam.output_folder import RUN_FILES, output_folder
        from lidarslam.outputs import write_outputs

        with output_folder(Path(out), "run", RUN_FILES, option="out") as folder:
            result, occupancy = track()
            extra: dict[str, Any] = {"input": log.source, "skipped_lines": log.skipped_lines}
            if log.skipped_lines:
                extra["warnings"] = [f"skipped {log.skipped_lines} unreadable line(s) of {log.source}"]
            written = write_outputs(
                folder,
                result,
                log.scans,
                cfg,
                ground_truth=log.ground_truth,
                extra=extra,
                laser_offset=log.laser_offset,
                built_map=(occupancy.pixels, occupancy.origin),
            )
    return LogRun(log, result.trajectory, occupancy, result.stats, result.graph_g2o or "", result.wall_seconds, written)
