"""`eval`'s frame and alignment, and what a run's files say about their frame (issue 20,
items 3, 5 and 6): the laser's poses scored from the offset the run recorded, the
alignments, the stamps of graph.g2o's vertices."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lidarslam import metrics
from lidarslam.io import read_tum, write_tum
from lidarslam.io.g2o import read_node_stamps, with_node_stamps
from lidarslam.se2 import relative
from lidarslam.types import Trajectory


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "lidarslam.cli", *args], capture_output=True, text=True, timeout=600)


def turning(n: int = 40) -> Trajectory:
    """A robot driving a quarter circle: its base and its laser move differently."""
    t = np.arange(n, dtype=np.float64)
    a = np.linspace(0.0, math.pi / 2, n)
    return Trajectory(t, np.stack([3.0 * np.sin(a), 3.0 * (1 - np.cos(a)), a], axis=1))


def relations_of(traj: Trajectory, path: Path) -> None:
    """Relations between each pose and the one 3 later, exactly as ``traj`` moves."""
    rel = relative(traj.poses[:-3], traj.poses[3:])
    path.write_text("".join(f"{t1} {t2} {float(x)!r} {float(y)!r} 0 0 0 {float(yaw)!r}\n"
                            for t1, t2, (x, y, yaw) in zip(traj.timestamps[:-3], traj.timestamps[3:], rel)))


@pytest.fixture()
def laser_run(tmp_path) -> tuple[Path, Path]:
    """A run's folder whose base trajectory carries a laser 0.5 m ahead, and relations of
    the laser's poses."""
    base = turning()
    offset = (0.5, 0.0, 0.0)
    run = tmp_path / "run"
    run.mkdir()
    write_tum(run / "trajectory.tum", base)
    (run / "metrics.json").write_text(json.dumps({"laser_offset": list(offset)}))
    rel = tmp_path / "laser.relations"
    relations_of(metrics.at_offset(base, offset), rel)
    return run / "trajectory.tum", rel


def test_the_laser_frame_is_scored_with_the_offset_the_run_recorded(laser_run, tmp_path):
    traj, rel = laser_run
    base = json.loads(cli("eval", str(traj), "--relations", str(rel), "--json").stdout)
    laser = json.loads(cli("eval", str(traj), "--relations", str(rel), "--frame", "laser", "--json").stdout)
    # The base's poses turn about another point than the laser's: only the laser's fit.
    assert base["frame"] == "base" and base["trans_abs_mean"] > 0.01, base
    assert laser["frame"] == "laser" and laser["laser_offset"] == [0.5, 0.0, 0.0]
    assert laser["trans_abs_mean"] < 1e-9, laser
    given = json.loads(
        cli("eval", str(traj), "--relations", str(rel), "--frame", "laser", "--laser-offset", "0.5,0,0", "--json").stdout
    )
    assert given["trans_abs_mean"] < 1e-9
    # Another offset given wins over the record (and is wrong here).
    other = json.loads(
        cli("eval", str(traj), "--relations", str(rel), "--frame", "laser", "--laser-offset", "0.2,0,0", "--json").stdout
    )
    assert other["trans_abs_mean"] > 0.001


@pytest.mark.parametrize(
    "args, message",
    [
        (["--frame", "laser"], "--frame laser needs the laser's offset"),
        (["--frame", "robot"], "--frame must be one of base, laser"),
        (["--laser-offset", "0.5,0,0"], "--laser-offset goes with --frame laser"),
        (["--frame", "laser", "--laser-offset", "1,2"], "--laser-offset must be x,y,yaw"),
        (["--align", "se2"], "--align applies to --ground-truth"),
    ],
)
def test_frame_options_refused_in_one_line(tmp_path, args, message):
    traj = tmp_path / "t.tum"  # no metrics.json beside it
    write_tum(traj, turning())
    rel = tmp_path / "r.relations"
    relations_of(turning(), rel)
    p = cli("eval", str(traj), "--relations", str(rel), *args)
    assert p.returncode == 2 and message in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr


def test_a_damaged_record_of_the_offset_names_the_file(laser_run):
    traj, rel = laser_run
    (traj.parent / "metrics.json").write_text(json.dumps({"laser_offset": [0.5, "x", 0]}))
    p = cli("eval", str(traj), "--relations", str(rel), "--frame", "laser")
    assert p.returncode == 2 and str(traj.parent / "metrics.json") in p.stderr and "laser_offset" in p.stderr, p.stderr


def test_the_alignments_lay_the_trajectory_over_the_ground_truth(tmp_path):
    gt = turning()
    # The estimate: the ground truth moved to start at the origin, plus a little noise,
    # its first heading 0.05 rad off (so "first" turns the rest that much).
    start = np.array([2.0, -1.0, 0.4])
    from lidarslam.se2 import compose, inverse

    est_poses = compose(inverse(gt.poses[0]), gt.poses)
    est_poses = est_poses + np.random.default_rng(0).normal(0.0, 0.01, est_poses.shape)
    est_poses[0, 2] += 0.05
    gt = Trajectory(gt.timestamps, compose(start, gt.poses))
    write_tum(tmp_path / "gt.tum", gt)
    write_tum(tmp_path / "est.tum", Trajectory(gt.timestamps, est_poses))
    got = {}
    for align in ("first", "se2", "none"):
        p = cli("eval", str(tmp_path / "est.tum"), "--ground-truth", str(tmp_path / "gt.tum"), "--align", align, "--json")
        assert p.returncode == 0, p.stderr
        got[align] = json.loads(p.stdout)
        assert got[align]["align"] == align
        want = metrics.ate(read_tum(tmp_path / "est.tum"), read_tum(tmp_path / "gt.tum"), align=align)["ate_rmse"]
        assert got[align]["ate_rmse"] == pytest.approx(want, rel=1e-12)
    # The rigid fit is the best rigid placement; the estimate left at the origin is metres off.
    assert got["se2"]["ate_rmse"] < 0.02 < got["first"]["ate_rmse"] < 1.0 < got["none"]["ate_rmse"]


def test_node_stamps_round_trip_through_the_g2o_text(tmp_path):
    g2o = "VERTEX_SE2 0 0.0 0.0 0.0\nVERTEX_SE2 1 1.0 0.0 0.0\nFIX 0\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\n"
    text = with_node_stamps(g2o, [10.5, 11.25])
    lines = text.splitlines()
    assert lines[0].startswith("# lidarslam pose graph")
    assert lines[1:4] == ["VERTEX_SE2 0 0.0 0.0 0.0", "# STAMP 0 10.500000000", "VERTEX_SE2 1 1.0 0.0 0.0"]
    (tmp_path / "g.g2o").write_text(text)
    assert read_node_stamps(tmp_path / "g.g2o") == {0: 10.5, 1: 11.25}
    # Still a g2o graph that `optimize` reads.
    p = cli("optimize", str(tmp_path / "g.g2o"), "--json")
    assert p.returncode == 0 and json.loads(p.stdout)["vertices"] == 2, p.stderr
    with pytest.raises(ValueError, match="vertex 1 has no stamp"):
        with_node_stamps(g2o, [10.5])
    (tmp_path / "bad.g2o").write_text("VERTEX_SE2 0 0 0 0\n# STAMP 0 x\n")
    with pytest.raises(Exception, match=r"bad.g2o:2: expected `# STAMP id t`"):
        read_node_stamps(tmp_path / "bad.g2o")


def test_evo_reproduces_the_ate_of_both_alignments(tmp_path):
    """evo's APE (translation part) on the same files, with --align_origin and --align, is
    our ATE with "first" and "se2" (an oracle: skipped without evo)."""
    pytest.importorskip("evo")
    from evo.core import metrics as evo_metrics
    from evo.core import sync
    from evo.tools import file_interface

    gt = turning()
    rng = np.random.default_rng(1)
    est = Trajectory(gt.timestamps, gt.poses + rng.normal(0.0, 0.02, gt.poses.shape) + [1.0, 2.0, 0.3])
    write_tum(tmp_path / "gt.tum", gt)
    write_tum(tmp_path / "est.tum", est)
    for align, flag in (("first", "align_origin"), ("se2", "align")):
        ref = file_interface.read_tum_trajectory_file(str(tmp_path / "gt.tum"))
        mine = file_interface.read_tum_trajectory_file(str(tmp_path / "est.tum"))
        ref, mine = sync.associate_trajectories(ref, mine, max_diff=0.01)
        if flag == "align_origin":
            mine.align_origin(ref)
        else:
            mine.align(ref)
        ape = evo_metrics.APE(evo_metrics.PoseRelation.translation_part)
        ape.process_data((ref, mine))
        ours = metrics.ate(read_tum(tmp_path / "est.tum"), read_tum(tmp_path / "gt.tum"), align=align)["ate_rmse"]
        assert ape.get_statistic(evo_metrics.StatisticsType.rmse) == pytest.approx(ours, rel=1e-9), align
