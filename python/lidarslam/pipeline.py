"""Running a matcher over a sequence of scans, and building the map.

The study's two algorithms track scan to scan without odometry: each new scan is
matched against the previous one and the estimated motion is added to the last pose
(translation only; the heading stays at its initial value).
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np

from lidarslam import _core
from lidarslam.config import Config, MapConfig, slam_settings
from lidarslam.io.g2o import with_node_stamps
from lidarslam.saved_state import Resumed
from lidarslam.types import Scan, Trajectory

STUDY_MATCHERS = ("pattern", "study-icp")
MATCHERS = ("slam",) + STUDY_MATCHERS


@dataclass
class RunResult:
    """A run's trajectory (one pose per input scan) and what it cost."""

    trajectory: Trajectory
    matcher: str
    seconds_per_scan: np.ndarray  # time spent matching each scan (0 for the first)
    wall_seconds: float
    empty_scans: int = 0  # scans with no usable return (the pose is held)
    scores: np.ndarray = field(default_factory=lambda: np.zeros(0))
    stats: dict = field(default_factory=dict)  # what the SLAM backend did (nodes, closures, ...)
    graph_g2o: str | None = None  # the pose graph, for `graph.g2o`
    finish_seconds: float = 0.0  # the final optimization (also counted in the last scan's time)
    # With run_slam's ``map_range``: each scan's returns for the map (base frame, within
    # ``map_key = (map_range, laser_offset)``), so that the map needs no second pass.
    map_points: list[np.ndarray] | None = None
    map_key: tuple[float, tuple[float, float, float]] | None = None
    # A run that resumed a saved system: the trajectory's first ``resumed_scans`` poses
    # are the saved run's, and ``map_prefix`` the saved part of the map (node poses and
    # returns within the map's range, see `saved_state`), before ``map_points``.
    resumed_scans: int = 0
    map_prefix: tuple[np.ndarray, list[np.ndarray]] | None = None
    state: bytes | None = None  # with run_slam's ``save_state``: the system, for `resume`


def _match_function(matcher: str, config: Config) -> Callable[[np.ndarray, np.ndarray], _core.MatchResult]:
    if matcher == "pattern":
        p = config.pattern
        return lambda prev, cur: _core.pattern_match(prev, cur, p.cells_per_m, p.search_distance)
    if matcher == "study-icp":
        c = config.study_icp
        if c.bins_per_m <= 0:
            raise ValueError(f"[study_icp] bins_per_m must be > 0, got {c.bins_per_m}")
        return lambda prev, cur: _core.study_icp(prev, cur, 1.0 / c.bins_per_m, c.top_bins)
    raise ValueError(f"unknown matcher {matcher!r} (known: {', '.join(MATCHERS)})")


def rotate(points: np.ndarray, theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return points @ np.array([[c, s], [-s, c]])


def slam_ranges(config: Config) -> tuple[float, float]:
    """The [slam] options' ``max_range_m`` (returns beyond it are dropped before tracking)
    and the submaps' ``grid_range_m`` (returns beyond it enter only ICP, not the grids
    or the map), from the core's effective options."""
    s = slam_settings(config)
    return float(s["max_range_m"]), float(s["frontend"]["submap"]["grid_range_m"])


def base_points(scan: Scan, laser_offset: tuple[float, float, float], max_range: float) -> np.ndarray:
    """A scan's returns within ``max_range`` in the robot base frame."""
    return to_base(scan.points(), laser_offset, max_range)


def to_base(p: np.ndarray, laser_offset: tuple[float, float, float], max_range: float) -> np.ndarray:
    """Points (N, 2) in the laser frame within ``max_range`` of it, in the robot base frame."""
    if len(p) and np.isfinite(max_range):
        p = p[np.hypot(p[:, 0], p[:, 1]) < max_range]
    x, y, th = laser_offset
    if x or y or th:
        p = rotate(p, -th) + (x, y)
    return np.ascontiguousarray(p, dtype=np.float64)


def map_range(config: Config, matcher: str) -> float:
    """The range within which a run's returns enter its map: the SLAM's grids hold the
    returns within ``[slam.frontend.submap] grid_range_m``, the study's matchers' maps all of them."""
    return min(slam_ranges(config)) if matcher == "slam" else float("inf")


T = TypeVar("T")
_END = object()
READ_AHEAD_SCANS = 64  # what `run` (and lidarslam.run) read and prepare ahead of the SLAM, in scans
READ_AHEAD_BATCH = 16  # scans handed from the reading thread to the SLAM at once


def _batched(items: Iterable[T], n: int) -> Iterator[list[T]]:
    batch: list[T] = []
    for item in items:
        batch.append(item)
        if len(batch) == n:
            yield batch
            batch = []
    if batch:
        yield batch


def read_ahead(items: Iterable[T], depth: int) -> Iterator[T]:
    """``items`` in order, produced by a background thread that stays at most ``depth``
    items ahead of the consumer. An exception of ``items`` is raised here, where the
    consumer reaches it. Closing this iterator (or leaving its loop) stops the thread,
    which closes ``items``' iterator."""
    q: queue.Queue = queue.Queue(maxsize=max(1, depth))
    stop = threading.Event()

    def put(item: object) -> bool:
        while not stop.is_set():
            try:
                q.put(item, timeout=0.05)
                return True
            except queue.Full:
                pass
        return False

    def work() -> None:
        it = iter(items)
        try:
            for item in it:
                if not put((True, item)):
                    return
            put((True, _END))
        except BaseException as e:  # handed to the consumer, raised there
            put((False, e))
        finally:
            close = getattr(it, "close", None)
            if close is not None:
                close()

    thread = threading.Thread(target=work, name="lidarslam-read-ahead", daemon=True)
    thread.start()
    try:
        while True:
            ok, item = q.get()
            if not ok:
                raise item
            if item is _END:
                return
            yield item
    finally:
        stop.set()
        thread.join()


def run_slam(
    scans: Iterable[Scan],
    config: Config,
    *,
    laser_offset: tuple[float, float, float] = (0.0, 0.0, 0.0),
    progress: Callable[[int], None] | None = None,
    odometry: bool = False,
    read_ahead_scans: int = 0,
    map_range: float | None = None,
    resume: Resumed | None = None,
    save_state: bool = False,
    view: Any = None,
) -> RunResult:
    """The full SLAM pipeline over ``scans`` (streamed); one pose per scan, of the robot base.
    With ``odometry`` each scan's ``Scan.odometry`` (where present) predicts its motion
    instead of the constant-velocity model.

    ``read_ahead_scans > 0``: a background thread reads ``scans`` and prepares their points
    while the core tracks (it releases the GIL), at most that many scans ahead; ``progress``
    is still called as each scan is tracked. The results are the same either way.
    ``map_range``: also keep each scan's returns within it for the map
    (``RunResult.map_points``), for :func:`build_map_pixels_from_points`.
    ``resume``: go on with a saved system (``saved_state.resume``) instead of a new one;
    ``save_state``: keep the system's state at the end (``RunResult.state``).
    ``view``: a :class:`lidarslam.viz.RerunView` that each scan, and the end, are
    logged to (outside the timed part)."""
    slam = resume.core if resume is not None else _core.Slam(config.slam)
    max_range = slam_ranges(config)[0]
    seconds: list[float] = []
    map_points: list[np.ndarray] | None = [] if map_range is not None else None
    empty = 0

    def prepared(scan: Scan) -> tuple[Scan, np.ndarray, np.ndarray | None]:
        pts = base_points(scan, laser_offset, max_range)
        mpts = base_points(scan, laser_offset, map_range) if map_range is not None else None
        return scan, pts, mpts

    start = time.perf_counter()
    items: Iterator[tuple[Scan, np.ndarray, np.ndarray | None]] = (prepared(s) for s in scans)
    if read_ahead_scans > 0:
        # Handed over in batches: one wake-up of the reader per batch, not per scan.
        batch = max(1, min(READ_AHEAD_BATCH, read_ahead_scans))
        batches = read_ahead(_batched(items, batch), max(1, read_ahead_scans // batch))
        items = (item for b in batches for item in b)
    try:
        for k, (scan, pts, mpts) in enumerate(items):
            empty += len(pts) == 0
            if map_points is not None:
                map_points.append(mpts)
            t0 = time.perf_counter()
            pose = slam.add_scan(float(scan.timestamp), pts, scan.odometry if odometry else None)
            seconds.append(time.perf_counter() - t0)
            if view is not None:
                view.scan(k, float(scan.timestamp), pose, pts, slam)
            if progress is not None:
                progress(k + 1)
    finally:
        items.close()
        if read_ahead_scans > 0:
            batches.close()
    if not seconds:
        raise ValueError("no scans to track")
    t0 = time.perf_counter()
    slam.finish()
    finish = time.perf_counter() - t0
    seconds[-1] += finish
    wall = time.perf_counter() - start
    stamps, poses = slam.trajectory()
    if view is not None:
        view.finish(len(seconds) - 1, float(stamps[-1]), slam)
    prefix = None
    if resume is not None and map_range is not None:
        prefix = resume.map_input(map_range)
    result = RunResult(
        Trajectory(stamps, poses),
        "slam",
        np.array(seconds),
        wall,
        empty,
        stats=dict(slam.stats()),
        graph_g2o=with_node_stamps(slam.graph_g2o(), slam.node_stamps()),
        finish_seconds=finish,
        map_points=map_points,
        map_key=(map_range, tuple(laser_offset)) if map_range is not None else None,
        resumed_scans=resume.scans if resume is not None else 0,
        map_prefix=prefix,
        state=bytes(slam.save_state()) if save_state else None,
    )
    # The system's memory (submaps, loop-closure grids) is freed now; hand it back, so
    # that what comes next (the map) does not add to it.
    del slam
    _core.release_free_memory()
    return result


def track(
    scans: Sequence[Scan],
    matcher: str,
    config: Config,
    *,
    progress: Callable[[int], None] | None = None,
) -> RunResult:
    """Scan-to-scan tracking with one of the study's matchers; the first pose is the origin."""
    if matcher == "slam":
        return run_slam(scans, config, progress=progress)
    match = _match_function(matcher, config)
    n = len(scans)
    if n == 0:
        raise ValueError("no scans to track")
    poses = np.zeros((n, 3))
    seconds = np.zeros(n)
    scores = np.zeros(n)
    heading = 0.0
    previous: np.ndarray | None = None
    empty = 0
    start = time.perf_counter()
    for k, scan in enumerate(scans):
        current = rotate(scan.points(), heading)
        if k > 0:
            poses[k] = poses[k - 1]
        if len(current) == 0:
            empty += 1
        elif previous is None:
            previous = current
        else:
            t0 = time.perf_counter()
            r = match(previous, current)
            seconds[k] = time.perf_counter() - t0
            poses[k, 0] += r.pose[0]
            poses[k, 1] += r.pose[1]
            scores[k] = r.score
            previous = current
        if progress is not None:
            progress(k + 1)
    wall = time.perf_counter() - start
    stamps = np.array([s.timestamp for s in scans], dtype=np.float64)
    return RunResult(Trajectory(stamps, poses), matcher, seconds, wall, empty, scores)


def build_map(
    poses: np.ndarray,
    scans: Iterable[Scan],
    cfg: MapConfig,
    *,
    laser_offset: tuple[float, float, float] = (0.0, 0.0, 0.0),
    max_range: float = float("inf"),
) -> tuple[np.ndarray, tuple[float, float]]:
    """Log-odds occupancy probabilities ``(H, W)`` (NaN = unknown, row 0 = lowest y) and
    the world position of cell (0, 0)'s lower-left corner. ``poses`` are of the robot
    base, one per scan; returns are used in the base frame, within ``max_range``."""
    return _core.occupancy_map(*_map_input(poses, scans, cfg, laser_offset, max_range), *_map_options(cfg))


def build_map_pixels(
    poses: np.ndarray,
    scans: Iterable[Scan],
    cfg: MapConfig,
    *,
    laser_offset: tuple[float, float, float] = (0.0, 0.0, 0.0),
    max_range: float = float("inf"),
) -> tuple[np.ndarray, tuple[float, float]]:
    """The map of :func:`build_map` as map_server grey values ``(H, W)`` uint8 (row 0 =
    lowest y; ``probabilities_to_pixels`` of build_map's probabilities, pixel for pixel),
    and its origin. Built in bands of rows: one byte per cell, for maps too large for a
    float grid of the whole map (the Freiburg hospital's has 65 million cells)."""
    return _core.occupancy_pixels(*_map_input(poses, scans, cfg, laser_offset, max_range), *_map_options(cfg))


def build_map_pixels_from_points(
    poses: np.ndarray, points: list[np.ndarray], cfg: MapConfig
) -> tuple[np.ndarray, tuple[float, float]]:
    """:func:`build_map_pixels` from each scan's returns already in the base frame and
    within range (``RunResult.map_points``). Empties ``points`` as it goes (its arrays
    are copied into one)."""
    return _core.occupancy_pixels(*_points_input(poses, points, cfg), *_map_options(cfg))


def _map_options(cfg: MapConfig) -> tuple[float, float, float, float, float]:
    if cfg.cell_m <= 0:
        raise ValueError(f"[map] cell_m must be > 0, got {cfg.cell_m}")
    return 1.0 / cfg.cell_m, cfg.margin, cfg.p_hit, cfg.p_miss, cfg.p_clamp


def _map_input(
    poses: np.ndarray,
    scans: Iterable[Scan],
    cfg: MapConfig,
    laser_offset: tuple[float, float, float],
    max_range: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Poses, every scan's returns (base frame) in one array, and each scan's offsets in it."""
    _map_options(cfg)
    return _points_input(poses, [base_points(s, laser_offset, max_range) for s in scans], cfg)


def _points_input(poses: np.ndarray, pts: list[np.ndarray], cfg: MapConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_map_input` from the scans' returns; empties ``pts``."""
    _map_options(cfg)
    if len(pts) != len(poses):
        raise ValueError(f"{len(poses)} poses for {len(pts)} scans")
    offsets = np.zeros(len(pts) + 1, dtype=np.int64)
    offsets[1:] = np.cumsum([len(p) for p in pts])
    allpts = np.concatenate(pts) if pts else np.zeros((0, 2))
    pts.clear()
    return (
        np.ascontiguousarray(poses, dtype=np.float64),
        np.ascontiguousarray(allpts, dtype=np.float64).reshape(-1, 2),
        offsets,
    )
