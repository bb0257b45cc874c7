"""The public Python API: lidarslam.Slam (a scan at a time), lidarslam.run and
lidarslam.read (a whole log), lidarslam.OccupancyMap, and the examples/ scripts."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import sim_room

import lidarslam
from lidarslam import metrics
from lidarslam.config import Config
from lidarslam.io import read_pgm_yaml, read_tum, write_carmen, write_tum
from lidarslam.pipeline import build_map_pixels_from_points, map_range, run_slam

ROOT = Path(__file__).resolve().parents[1]
SCANS = 300
OFFSET = (0.12, -0.05, 0.2)  # a laser mounted off the base's centre, turned


@pytest.fixture(scope="module")
def room() -> tuple[Config, list[lidarslam.Scan], lidarslam.Trajectory]:
    """The first 300 scans of the simulated room (`sim_room`)."""
    return sim_room.room(seed=3, scans=SCANS)


def test_streaming_gives_the_pipelines_trajectory_graph_and_map_bit_for_bit(room) -> None:
    cfg, scans, _ = room
    reference = run_slam(scans, cfg, laser_offset=OFFSET, map_range=map_range(cfg, "slam"))
    slam = lidarslam.Slam(cfg, laser_offset=OFFSET)
    for s in scans:
        pose = slam.add_scan(s.ranges, s.angle_min, s.angle_increment, s.timestamp, range_min=s.range_min, range_max=s.range_max)
        assert pose.shape == (3,)
    slam.finish()
    got = slam.trajectory()
    assert len(slam) == len(got) == SCANS
    assert np.array_equal(got.timestamps, reference.trajectory.timestamps)
    assert np.array_equal(got.poses, reference.trajectory.poses)
    assert slam.graph_g2o() == reference.graph_g2o
    assert slam.stats["loop_closures"] == reference.stats["loop_closures"] > 0
    pixels, origin = build_map_pixels_from_points(reference.trajectory.poses, reference.map_points, cfg.map)
    occupancy = slam.map()
    assert np.array_equal(occupancy.pixels, pixels) and occupancy.origin == tuple(origin)
    assert occupancy.occupied.sum() > 100 and occupancy.free.sum() > occupancy.occupied.sum()


def test_each_scan_returns_its_pose_estimate_and_optimize_lets_the_run_go_on(room) -> None:
    cfg, scans, gt = room
    slam = lidarslam.Slam(cfg)
    for k, s in enumerate(scans):
        pose = slam.add(s)
        if k in (1, 150, 250):
            np.testing.assert_allclose(pose, slam.trajectory().poses[-1], atol=1e-9)
        if k == 250:
            before = slam.stats["optimizations"]
            assert slam.stats["loop_closures"] > 0
            slam.optimize()
            assert slam.stats["optimizations"] > before
    slam.finish()
    slam.finish()  # nothing added since: no second final optimization
    est = slam.trajectory()
    assert len(est) == SCANS
    assert metrics.evaluate(est, gt)["ate_rmse"] < 0.02


def test_points_and_scans_are_the_same_input(room) -> None:
    cfg, scans, _ = room
    a, b = lidarslam.Slam(cfg, keep_map=False), lidarslam.Slam(cfg, keep_map=False)
    for s in scans[:60]:
        assert np.array_equal(a.add(s), b.add_points(s.points(), s.timestamp))
    # A scan's odometry is ignored unless asked for (as `run` without --odometry).
    c, d = lidarslam.Slam(cfg, keep_map=False), lidarslam.Slam(cfg, keep_map=False)
    for k, s in enumerate(scans[:60]):
        odd = dataclasses.replace(s, odometry=(0.05 * k, 0.0, 0.01 * k))
        c.add(odd)
        d.add(odd, use_odometry=True)
    assert np.array_equal(c.trajectory().poses, a.trajectory().poses)
    assert not np.array_equal(d.trajectory().poses, a.trajectory().poses)
    b.add_points(np.zeros((0, 2)), scans[60].timestamp)  # no returns: the pose is held
    assert b.empty_scans == 1
    with pytest.raises(lidarslam.InputError, match="keep_map=False"):
        a.map()


def test_options_are_keywords_of_the_slam_table_and_checked() -> None:
    slam = lidarslam.Slam(loop_closure={"enabled": False})
    assert slam.config.slam == {"loop_closure": {"enabled": False}}
    assert lidarslam.Slam({"slam": {"loop_closure": {"enabled": False}}}).config.slam == slam.config.slam
    with pytest.raises(lidarslam.InputError, match="did you mean"):
        lidarslam.Slam(loop_closure={"enabeld": False})
    with pytest.raises(lidarslam.InputError, match="max_range_m"):
        lidarslam.Slam(max_range_m=-1.0)
    with pytest.raises(TypeError, match="config must be"):
        lidarslam.Slam(3)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda s: s.add_scan(np.ones((2, 3)), 0.0, 0.01, 0.0), "ranges must be a 1-D array"),
        (lambda s: s.add_scan(np.ones(10), float("nan"), 0.01, 0.0), "angle_min must be finite"),
        (lambda s: s.add_scan(np.ones(10), 0.0, 0.01, float("inf")), "stamp must be finite"),
        (lambda s: s.add_points(np.ones((4, 3)), 0.0), r"points must be an \(N, 2\) array"),
        (lambda s: s.add_scan(np.ones(10), 0.0, 0.01, 0.0, odometry=(0.0, 1.0)), "odometry must be"),
        (lambda s: s.map(), "no scans yet"),
    ],
)
def test_bad_input_is_an_input_error(call, message) -> None:
    with pytest.raises(lidarslam.InputError, match=message):
        call(lidarslam.Slam())
    with pytest.raises(lidarslam.InputError, match="laser_offset must be finite"):
        lidarslam.Slam(laser_offset=(0.0, float("nan"), 0.0))


def test_a_map_saved_is_a_map_server_map(room, tmp_path) -> None:
    cfg, scans, _ = room
    slam = lidarslam.Slam(cfg)
    for s in scans[:100]:
        slam.add(s)
    occupancy = slam.map(cell_m=0.1)
    assert occupancy.cell_m == 0.1
    pgm = occupancy.save(tmp_path / "office.yaml")
    assert pgm == tmp_path / "office.pgm" and pgm.is_file()
    probabilities, resolution, origin = read_pgm_yaml(tmp_path / "office.yaml")
    assert resolution == 0.1 and origin == pytest.approx(occupancy.origin)
    np.testing.assert_array_equal(np.isnan(probabilities), occupancy.unknown)
    np.testing.assert_allclose(probabilities[~occupancy.unknown], occupancy.occupancy[~occupancy.unknown], atol=1e-6)
    x0, x1, y0, y1 = occupancy.extent
    assert occupancy.cell_of(x0 + 0.05, y1 - 0.05) == (occupancy.shape[0] - 1, 0)
    assert (x1 - x0, y1 - y0) == pytest.approx((occupancy.shape[1] * 0.1, occupancy.shape[0] * 0.1))


@pytest.fixture(scope="module")
def log_folder(room, tmp_path_factory) -> Path:
    """The room's scans as a `lidarslam simulate` folder."""
    _, scans, gt = room
    folder = tmp_path_factory.mktemp("room")
    write_carmen(folder / "scans.log", scans)
    write_tum(folder / "ground_truth.tum", gt)
    return folder


def test_read_and_run_a_log_as_the_command_line_does(room, log_folder, tmp_path) -> None:
    cfg, _, gt = room
    log = lidarslam.read(log_folder)
    assert len(log) == SCANS and log.laser_offset == (0.0, 0.0, 0.0) and log.ground_truth is not None
    scans = list(log)
    assert len(scans) == SCANS and isinstance(scans[0], lidarslam.Scan)
    seen: list[tuple[int, int]] = []
    out = tmp_path / "out"
    run = lidarslam.run(log_folder, cfg, out=out, progress=lambda done, total: seen.append((done, total)))
    assert seen[0] == (1, SCANS) and seen[-1] == (SCANS, SCANS) and len(seen) == SCANS
    # The files of `lidarslam run`, and the same trajectory in them.
    written = read_tum(out / "trajectory.tum")
    np.testing.assert_allclose(written.poses, run.trajectory.poses, atol=1e-8)
    assert run.metrics is not None and run.metrics["ate_rmse"] < 0.02
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["trajectory.tum", "ground_truth.tum", "map.yaml", "map.pgm", "map.png", "graph.g2o", "metrics.json"]
    )
    _, resolution, origin = read_pgm_yaml(out / "map.yaml")
    assert origin == pytest.approx(run.map.origin) and resolution == run.map.cell_m
    # Without `out`, nothing is written, and the result is the same.
    again = lidarslam.run(log_folder, cfg)
    assert again.metrics is None and np.array_equal(again.trajectory.poses, run.trajectory.poses)
    assert again.graph_g2o == run.graph_g2o and np.array_equal(again.map.pixels, run.map.pixels)
    with pytest.raises(lidarslam.InputError, match="no such file"):
        lidarslam.run(tmp_path / "missing.bag")


def _example(name: str, *args: str, cwd: Path) -> str:
    done = subprocess.run(
        [sys.executable, str(ROOT / "examples" / name), *args], cwd=cwd, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
    return done.stdout


def test_the_stream_example_runs(tmp_path) -> None:
    out = _example("stream_scans.py", "--scans", "300", "--out", str(tmp_path / "m"), cwd=tmp_path)
    assert "300 poses" in out and (tmp_path / "m" / "map.yaml").is_file() and (tmp_path / "m" / "map.pgm").is_file()


def test_the_run_example_runs(log_folder, tmp_path) -> None:
    out = _example("run_a_log.py", str(log_folder), "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert f"{SCANS} poses" in out and "ATE RMSE" in out and (tmp_path / "o" / "metrics.json").is_file()


@pytest.mark.parametrize("module", ["lidarslam.streaming", "lidarslam.occupancy_map"])
def test_the_docstrings_examples_run(module) -> None:
    import doctest
    import importlib

    failed, attempted = doctest.testmod(importlib.import_module(module))
    assert attempted > 0 and failed == 0
