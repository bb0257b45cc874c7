"""Localization on a saved map: lidarslam.Localizer, lidarslam.localize and
`lidarslam localize`, on a map the SLAM made of a simulated room."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import sim_room

import lidarslam
from lidarslam.config import Config
from lidarslam.io import read_pgm_yaml, read_tum, write_carmen, write_tum
from lidarslam.se2 import relative

SCANS = 400


@pytest.fixture(scope="module")
def mapped(tmp_path_factory) -> tuple[Config, list[lidarslam.Scan], lidarslam.Trajectory, Path]:
    """The first 400 scans of the simulated room (`sim_room`) mapped by the SLAM, and
    the map's YAML. The map's frame is the SLAM's (its origin the first scan's pose),
    not the ground truth's."""
    cfg, scans, gt = sim_room.room(seed=7, scans=SCANS)
    slam = lidarslam.Slam(cfg)
    for s in scans:
        slam.add(s)
    slam.finish()
    folder = tmp_path_factory.mktemp("map")
    slam.map().save(folder / "map.yaml")
    return cfg, scans, gt, folder / "map.yaml"


def test_a_robot_is_found_on_the_map_without_an_initial_pose(mapped) -> None:
    cfg, scans, gt, yaml = mapped
    loc = lidarslam.Localizer(yaml, cfg)
    first = loc.add(scans[150])  # midway: nowhere near the map's origin
    assert first.found and first.localized and first.score > 0.7
    for s in scans[151:]:
        r = loc.add(s)
        assert r.localized and not r.found
    est = loc.trajectory()
    # The map's frame is the SLAM's, whose origin is the first scan's pose: the truth in
    # that frame, compared as it is (no alignment: the pose on the map is what is tested).
    truth = relative(gt.poses[0], gt.poses[150:])
    error = np.hypot(*(est.poses[:, :2] - truth[:, :2]).T)
    assert error.max() < 0.05, error.max()
    assert loc.stats == {"scans": SCANS - 150, "global_searches": 1, "found": 1, "lost": 0, "unlocalized": 0}
    assert loc.localized.all() and len(est) == SCANS - 150


def test_an_initial_pose_is_tracked_from(mapped) -> None:
    cfg, scans, _, yaml = mapped
    loc = lidarslam.Localizer(yaml, cfg, initial_pose=(0.0, 0.0, 0.0))
    for s in scans[:50]:
        loc.add(s)
    assert loc.stats["global_searches"] == 0 and np.abs(loc.trajectory().poses[0]).max() < 0.05


def test_scans_of_another_place_are_not_localized(mapped) -> None:
    cfg, _, _, yaml = mapped
    loc = lidarslam.Localizer(yaml, cfg)
    # A round room of 1.5 m radius: nothing like it on the map.
    r = loc.add_scan(np.full(360, 1.5), -np.pi, 2 * np.pi / 360, 0.0)
    assert not r.localized and r.score == 0.0
    assert loc.stats["unlocalized"] == 1


def test_localize_writes_the_run_files_and_the_command_line_agrees(mapped, tmp_path) -> None:
    cfg, scans, gt, yaml = mapped
    log = tmp_path / "log"
    log.mkdir()
    write_carmen(log / "scans.log", scans[100:300])
    write_tum(log / "ground_truth.tum", lidarslam.Trajectory(gt.timestamps[100:300], gt.poses[100:300]))
    out = tmp_path / "out"
    run = lidarslam.localize(log, yaml, cfg, out=out)
    assert run.metrics["localized_scans"] == 200 and run.stats["found"] == 1
    assert sorted(p.name for p in out.iterdir()) == ["map.pgm", "map.png", "map.yaml", "metrics.json", "trajectory.tum"]
    written = read_tum(out / "trajectory.tum")
    np.testing.assert_allclose(written.poses, run.trajectory.poses, atol=1e-8)
    assert read_pgm_yaml(out / "map.yaml")[2] == pytest.approx(read_pgm_yaml(yaml)[2])
    p = subprocess.run(
        [sys.executable, "-m", "lidarslam.cli", "localize", str(log), "--map", str(yaml), "--out", str(tmp_path / "cli")],
        capture_output=True, text=True, timeout=600,
    )
    assert p.returncode == 0, p.stderr
    assert "200 of 200" in p.stdout
    cli_traj = read_tum(tmp_path / "cli" / "trajectory.tum")
    np.testing.assert_array_equal(cli_traj.poses, written.poses)
    m = json.loads((tmp_path / "cli" / "metrics.json").read_text())
    assert m["localization"]["found"] == 1 and m["scans"] == 200


def test_a_bad_map_is_one_line_and_status_2(mapped, tmp_path) -> None:
    _, scans, _, _ = mapped
    log = tmp_path / "log"
    log.mkdir()
    write_carmen(log / "scans.log", scans[:5])
    bad = tmp_path / "bad.yaml"
    bad.write_text("image: nothing.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    for args, words in (
        (["--map", str(bad)], "nothing.pgm: no such file"),
        (["--map", str(tmp_path / "missing.yaml")], "missing.yaml: no such file"),
        (["--map", str(bad), "--initial-pose", "1,2"], "--initial-pose must be x,y,yaw"),
    ):
        p = subprocess.run(
            [sys.executable, "-m", "lidarslam.cli", "localize", str(log), *args, "--out", str(tmp_path / "o")],
            capture_output=True, text=True, timeout=120,
        )
        lines = p.stderr.strip().splitlines()
        assert p.returncode == 2 and len(lines) == 1 and words in lines[0], p.stderr
    empty = tmp_path / "empty.yaml"
    lidarslam.OccupancyMap(np.full((20, 20), 254, np.uint8), 0.05, (0.0, 0.0)).save(empty)
    with pytest.raises(lidarslam.InputError, match="occupied cells"):
        lidarslam.Localizer(empty)
