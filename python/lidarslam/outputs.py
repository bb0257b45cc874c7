"""What `run` and `demo` write: trajectory, map (PGM + YAML + PNG), metrics."""

from __future__ import annotations

import json
import math
import resource
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from lidarslam import metrics
from lidarslam.config import Config
from lidarslam.io import write_map_pixels, write_tum
from lidarslam.io._files import atomic_write
from lidarslam.pipeline import RunResult, build_map_pixels, build_map_pixels_from_points, map_range
from lidarslam.plot import render_map_pixels_png
from lidarslam.se2 import compose, inverse
from lidarslam.types import Scan, Trajectory

EMPTY_WARNING = 0.1  # more than this fraction of scans without a return is a warning
EST_COLOR = (220, 40, 40)
GT_COLOR = (30, 120, 230)


def peak_memory_mb() -> float:
    """Peak resident memory of this process so far (MiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _finite(d: dict[str, Any]) -> dict[str, Any]:
    """NaN/inf are not JSON: they become null (in nested dicts too)."""
    def fix(v: Any) -> Any:
        if isinstance(v, dict):
            return {k: fix(x) for k, x in v.items()}
        return None if isinstance(v, float) and not math.isfinite(v) else v

    return fix(d)


def write_json(path: str | Path, data: dict[str, Any]) -> None:
    with atomic_write(path) as f:
        json.dump(_finite(data), f, indent=2, sort_keys=False)
        f.write("\n")


def aligned_ground_truth(est: Trajectory, gt: Trajectory, max_dt: float) -> np.ndarray:
    """Ground-truth poses moved into the estimate's frame (first poses coincide), to draw them."""
    i_est, i_gt = metrics.associate(est, gt, max_dt=max_dt)
    k_est, k_gt = i_est[0], i_gt[0]
    t = compose(est.poses[k_est], inverse(gt.poses[k_gt]))
    return compose(np.broadcast_to(t, gt.poses.shape), gt.poses)


def _strictly_timed(traj: Trajectory) -> tuple[Trajectory, tuple[str, ...], list[str]]:
    """``traj`` (in tracking order) for trajectory.tum: in time order, with the file's
    comments and warnings. A log where
    most scans share their stamp with another (every stamp equal, or a few stamps for
    thousands of scans) cannot be matched by time: its poses are numbered instead (the
    first stamp plus the scan's index, in seconds), as the file's header says. A few
    shared stamps are only warned of (``eval`` refuses to match those poses), as are stamps
    that go backwards in the order tracked."""
    t = traj.timestamps
    shared = len(t) - len(np.unique(t))
    back = int(np.count_nonzero(np.diff(t) < 0))
    notes = [
        f"{back} scan{'s are' if back > 1 else ' is'} stamped earlier than the scan before: the scans were tracked "
        "in the order read (a ROS1 bag's header.seq, else the order recorded), and trajectory.tum lists them by stamp"
    ] if back else []
    if shared == 0:
        return traj.in_time_order(), (), notes
    if 2 * shared <= len(t):
        notes.insert(0, f"{shared} scans share their stamp with an earlier one: eval cannot match them by time")
        return traj.in_time_order(), (), notes
    # Numbered in the order the scans were tracked (the sensor's), not sorted by stamp.
    t0 = float(t[0])
    renumbered = Trajectory(t0 + np.arange(len(t), dtype=np.float64), traj.poses)
    distinct = len(t) - shared
    comment = (f"stamps: the log's {len(t)} scans have only {distinct} distinct stamps; the stamps here are {t0!r} "
               "plus the scan's index (0, 1, 2, ...), in seconds")
    note = (f"the log's {len(t)} scans have only {distinct} distinct stamps: trajectory.tum numbers its poses "
            f"{t0!r} + 0, 1, 2, ... s instead (see its header); pair it with a ground truth by order, not by time")
    return renumbered, (comment,), [note]


def trajectory_frame(laser_offset: tuple[float, float, float]) -> str:
    """trajectory.tum's comment on what its poses are of, and in which frame."""
    x, y, yaw = (float(v) for v in laser_offset)
    return (f"frame: the robot base's poses (the laser at x={x!r} y={y!r} yaw={yaw!r} on it) in the map frame, "
            "whose origin is the first scan's pose; a ground truth starts elsewhere: align the two "
            "(lidarslam eval --align, evo --align_origin)")


GROUND_TRUTH_FRAME = "frame: the ground truth's own (the simulated world's); trajectory.tum starts at the origin instead"


def write_outputs(
    out: Path,
    result: RunResult,
    scans: Sequence[Scan],
    config: Config,
    *,
    ground_truth: Trajectory | None = None,
    extra: dict[str, Any] | None = None,
    laser_offset: tuple[float, float, float] = (0.0, 0.0, 0.0),
    built_map: tuple[np.ndarray, tuple[float, float]] | None = None,
) -> dict[str, Any]:
    """Writes every output file of a run into ``out``; returns the metrics written.
    ``built_map``: the map's pixels and origin, if the caller has built them already.

    Runtime keys of metrics.json: ``wall_seconds`` (the tracking loop, reading included),
    ``ms_per_scan_mean`` / ``_median`` / ``_p95`` (matching time of every scan after the
    first), ``ms_per_scan_quarters`` (the mean of the same times in each quarter of the
    run, in order, without the final optimization), ``finish_seconds`` (slam only: the
    final optimization, counted in the last scan's time), ``peak_memory_mb`` (peak
    resident memory of the whole run, the map files written) and
    ``peak_memory_mb_before_map`` (before the map: reading and tracking).
    """
    out.mkdir(parents=True, exist_ok=True)
    traj = result.trajectory
    # The map is a grid too: it holds the returns the SLAM's grids hold.
    max_range = map_range(config, result.matcher)
    peak_before_map = peak_memory_mb()  # reading and matching, without the map's grids and images
    kept = result.map_points
    if built_map is not None:
        pixels, origin = built_map
    elif kept is not None and result.map_key == (max_range, tuple(laser_offset)) and len(kept) == len(traj) - result.resumed_scans:
        # The returns run_slam kept for the map: no second pass over the input.
        result.map_points, result.map_key = None, None  # consumed (emptied) by the map
        poses = traj.poses
        if result.map_prefix is not None:  # a resumed run: the saved part first
            old_poses, old_points = result.map_prefix
            poses, kept = np.concatenate([old_poses, poses[result.resumed_scans :]]), old_points + kept
        pixels, origin = build_map_pixels_from_points(poses, kept, config.map)
    else:
        pixels, origin = build_map_pixels(traj.poses, scans, config.map, laser_offset=laser_offset, max_range=max_range)
    timed = result.seconds_per_scan[1:] if len(scans) > 1 else result.seconds_per_scan
    timing = metrics.timing_stats(timed)
    # Growth of the cost with the map: the same per-scan times (after the first scan) in
    # four consecutive quarters, without the final optimization (`finish_seconds`).
    per_scan = np.array(timed, dtype=np.float64)
    per_scan[-1] -= result.finish_seconds
    timing["ms_per_scan_quarters"] = metrics.ms_per_scan_parts(per_scan, 4) if len(per_scan) >= 4 else None
    duration = traj.duration
    m: dict[str, Any] = {
        "matcher": result.matcher,
        "scans": len(traj),
        "empty_scans": result.empty_scans,
        "wall_seconds": result.wall_seconds,
        **timing,
        "log_seconds": duration,
        "real_time_factor": duration / result.wall_seconds if result.wall_seconds > 0 else None,
        "peak_memory_mb": None,  # once the map files are written, below
        "peak_memory_mb_before_map": peak_before_map,
        # The offset the trajectory's base poses were computed with: `eval --frame laser`.
        "laser_offset": [float(v) for v in laser_offset],
    }
    if result.matcher == "slam":
        m["finish_seconds"] = result.finish_seconds
    drawn = [(traj.poses[:, :2], EST_COLOR, "estimate")]
    if ground_truth is not None:
        m.update(metrics.evaluate(traj, ground_truth, max_dt=config.run.max_dt))
        gt_drawn = aligned_ground_truth(traj, ground_truth, config.run.max_dt)
        drawn.insert(0, (gt_drawn[:, :2], GT_COLOR, "ground truth"))
        write_tum(out / "ground_truth.tum", ground_truth, comments=(GROUND_TRUTH_FRAME,))
    if result.stats:
        m["slam"] = result.stats
    if extra:
        m.update(extra)
    m["warnings"] = list(m.get("warnings") or [])
    empty = result.empty_scans
    if len(traj) and empty > EMPTY_WARNING * len(traj):
        m["warnings"].append(
            f"{empty} of {len(traj)} scans ({100.0 * empty / len(traj):.0f}%) have no return within range: their poses are held"
        )
    lost = (result.stats or {}).get("lost") or 0
    if lost:
        m["warnings"].append(
            f"tracking was lost {lost} time{'s' if lost > 1 else ''} (scans in a row that the map did not explain): "
            "the map was started afresh there, and loop closure ties the new part to the old one only where it "
            "finds the place again; look at map.png"
        )
    ordered, comments, notes = _strictly_timed(traj)
    m["warnings"].extend(notes)
    write_tum(out / "trajectory.tum", ordered, comments=(trajectory_frame(laser_offset), *comments))
    if result.graph_g2o is not None:
        with atomic_write(out / "graph.g2o") as f:
            f.write(result.graph_g2o)
    write_map_pixels(out / "map.pgm", out / "map.yaml", pixels, config.map.cell_m, origin)
    render_map_pixels_png(out / "map.png", pixels, config.map.cell_m, origin, drawn)
    m["peak_memory_mb"] = peak_memory_mb()
    write_json(out / "metrics.json", m)
    return m
