"""End to end on real logs (skips when ../shared/data is absent)."""

from __future__ import annotations

import dataclasses
import itertools
import json
import subprocess
import sys

import numpy as np

from lidarslam import metrics
from lidarslam.config import Config
from lidarslam.io import Relations, read_bag, read_relations, read_tum
from lidarslam.pipeline import run_slam

# Bounds leave about 25% room above what the default config measured (deterministic);
# the figures are printed with `pytest -s`.
FR079_BOUND_TRANS, FR079_BOUND_ROT = 0.04, 0.42  # laser frame, first 1500 scans; measured 0.0291 m, 0.353 deg
INTEL_BOUND_TRANS, INTEL_BOUND_ROT = 0.02, 0.30  # the benchmark's targets; measured 0.0158 m, 0.246 deg
INTEL_3000_BOUND_TRANS, INTEL_3000_BOUND_ROT = 0.019, 0.25  # first 3000 scans at 1 deg steps; measured 0.0151 m, 0.195 deg
# Whole log; measured 0.1261 m, 0.902 deg (0.2098 m scoring every point, 4.64 m without the
# global search); perturbed ranges (seeds 1-6) gave 0.126-0.137 m and once 0.389 m.
HOSPITAL_WHOLE_BOUND_TRANS, HOSPITAL_WHOLE_BOUND_ROT = 0.17, 1.15
FR079_ALIASED_BOUND = 0.05  # laser frame, whole log, twice the loop searches; measured 0.0414 m (0.45 m in the eighth session)


def test_run_on_the_ccny_bag(shared_data, tmp_path):
    bag = shared_data / "ccny-scan-tools-demo" / "demo.bag"
    out = tmp_path / "ccny"
    p = subprocess.run(
        [sys.executable, "-m", "lidarslam.cli", "run", str(bag), "--out", str(out)], capture_output=True, text=True, timeout=600
    )
    assert p.returncode == 0, p.stderr
    traj = read_tum(out / "trajectory.tum")
    assert len(traj) == 360
    m = json.loads((out / "metrics.json").read_text())
    assert m["scans"] == 360 and (out / "graph.g2o").stat().st_size > 0
    # A hand-held 36 s walk: it moves, and no step jumps.
    steps = np.hypot(*np.diff(traj.poses[:, :2], axis=0).T)
    assert steps.max() < 0.3 and np.hypot(*traj.poses[-1, :2]) > 0.5


def slam_on_first_scans(bag_path, relations_path, n, angle_convention="message"):
    """The default SLAM on a bag's first ``n`` scans (no odometry): the bag, the result,
    and the relations among those scans."""
    bag = read_bag(bag_path, odometry=False, angle_convention=angle_convention)
    scans = list(itertools.islice(bag, n))
    r = run_slam(scans, Config(), laser_offset=bag.info.laser_offset)
    rel = read_relations(relations_path)
    last = scans[-1].timestamp
    keep = (rel.t1 <= last) & (rel.t2 <= last)
    return bag, r, Relations(rel.t1[keep], rel.t2[keep], rel.x[keep], rel.y[keep], rel.yaw[keep])


def test_freiburg_079_first_1500_scans_accuracy(shared_data):
    bag, r, sub = slam_on_first_scans(shared_data / "fr079" / "fr079.orig.bag", shared_data / "fr079" / "fr079.relations", 1500)
    # Freiburg 079's relations are of the laser's poses (BENCHMARKS.md)
    e = metrics.relations_error(metrics.at_offset(r.trajectory, bag.info.laser_offset), sub)
    print(f"\nfr079 first 1500 scans: {e['trans_abs_mean']:.4f} m, {e['rot_abs_mean']:.3f} deg")
    assert e["n"] > 300
    # A dense log: the frontend's wide searches, for sparse logs, never run (regime.rs).
    assert r.stats["wide_searches"] == 0, r.stats
    assert e["trans_abs_mean"] < FR079_BOUND_TRANS, e
    assert e["rot_abs_mean"] < FR079_BOUND_ROT, e


def test_intel_whole_log_meets_the_benchmark_targets(shared_data):
    """The whole Intel log (13631 scans, read in sensor order), default config, no odometry."""
    bag = read_bag(shared_data / "intel" / "intel.orig.bag", odometry=False)
    r = run_slam(bag, Config(), laser_offset=bag.info.laser_offset)
    assert len(r.trajectory) == 13631
    e = metrics.relations_error(r.trajectory, read_relations(shared_data / "intel" / "intel.relations"))
    print(f"\nIntel: {e['trans_abs_mean']:.4f} m, {e['rot_abs_mean']:.3f} deg, {r.stats['loop_closures']} closures")
    assert e["n"] == 2984 and e["unmatched"] == 0
    assert e["trans_abs_mean"] < INTEL_BOUND_TRANS, e
    assert e["rot_abs_mean"] < INTEL_BOUND_ROT, e


def turn_scale(trajectory, rel: Relations, max_gap: int = 30) -> float:
    """Least-squares factor of our turn over the relation's, over the relations at most
    ``max_gap`` scans apart that turn more than 0.1 rad."""
    t = trajectory.timestamps
    i = np.abs(t[None, :] - rel.t1[:, None]).argmin(axis=1)
    j = np.abs(t[None, :] - rel.t2[:, None]).argmin(axis=1)
    ours = np.angle(np.exp(1j * (trajectory.poses[j, 2] - trajectory.poses[i, 2])))
    keep = (np.abs(j - i) <= max_gap) & (np.abs(rel.yaw) > 0.1)
    return float(np.sum(ours[keep] * rel.yaw[keep]) / np.sum(rel.yaw[keep] ** 2))


def test_intel_at_carmen_beam_spacing_turns_as_its_relations(shared_data):
    """The Intel bag's converter spread 180 beams over pi/179; read at CARMEN's 1 deg
    steps, the estimated turns match the relations' scale, where at the messages'
    spacing, whose angles are 0.56% too wide, they turn 0.3% too far (first 3000 scans:
    0.99928 against 1.00307 measured; the whole log's errors are in BENCHMARKS.md)."""
    bag, r, sub = slam_on_first_scans(
        shared_data / "intel" / "intel.orig.bag", shared_data / "intel" / "intel.relations", 3000, angle_convention="carmen"
    )
    e = metrics.relations_error(r.trajectory, sub)
    scale = turn_scale(r.trajectory, sub)
    print(f"\nIntel's first 3000 scans at 1 deg steps: {e['trans_abs_mean']:.4f} m, {e['rot_abs_mean']:.3f} deg, "
          f"turn scale {scale:.5f}")
    assert e["n"] > 500
    assert abs(scale - 1.0) < 0.0012, scale
    assert e["trans_abs_mean"] < INTEL_3000_BOUND_TRANS and e["rot_abs_mean"] < INTEL_3000_BOUND_ROT, e


def test_freiburg_079_look_alike_offices_do_not_bend_the_map(shared_data):
    """Twice the loop searches (every 5th node) on the whole Freiburg 079 log. Its rows of
    identical offices once gave four closures 2.4-3.7 m off that agreed with each other
    and bent the map (0.45 m); a limit on how far a closure may move its node held them
    off. The limit also held back every true closure of a drifted loop and is gone: the
    checks since then keep the offices out without it (0.0414 m measured)."""
    bag = read_bag(shared_data / "fr079" / "fr079.orig.bag", odometry=False)
    cfg = Config()
    cfg = dataclasses.replace(cfg, slam={"loop_closure": {"every": 5}})
    r = run_slam(bag, cfg, laser_offset=bag.info.laser_offset)
    e = metrics.relations_error(
        metrics.at_offset(r.trajectory, bag.info.laser_offset), read_relations(shared_data / "fr079" / "fr079.relations")
    )
    print(f"\nfr079, loop search every 5th node: {e['trans_abs_mean']:.4f} m, {r.stats['loop_closures']} closures")
    assert e["trans_abs_mean"] < FR079_ALIASED_BOUND, e


def test_hospital_whole_log_return_is_closed_by_the_global_search(shared_data):
    """The whole Freiburg hospital log, default config. Its return reaches the first
    loop's junction 90-110 m and about 20 deg from where tracking puts it, beyond any
    local window: the global search ties it back (without it: 4.64 m)."""
    bag = read_bag(shared_data / "fr-clinic" / "fr-clinic_robotlaser.orig.bag", odometry=False)
    r = run_slam(bag, Config(), laser_offset=bag.info.laser_offset)
    e = metrics.relations_error(r.trajectory, read_relations(shared_data / "fr-clinic" / "fr-clinic.relations"))
    print(f"\nhospital: {e['trans_abs_mean']:.4f} m, {e['rot_abs_mean']:.3f} deg, {r.stats['global_closures']} global closures")
    assert e["n"] == 2820 and e["unmatched"] == 0
    assert r.stats["global_closures"] >= 1
    assert e["trans_abs_mean"] < HOSPITAL_WHOLE_BOUND_TRANS, e
    assert e["rot_abs_mean"] < HOSPITAL_WHOLE_BOUND_ROT, e
    # The return's drive back along the west corridor to the start, the other way round
    # (relations from the log's first 300 s to its last 210 s): closed only because the
    # closure scores count where the first pass saw. Measured 0.37 m (3.28 m before).
    rel = read_relations(shared_data / "fr-clinic" / "fr-clinic.relations")
    start, end = r.trajectory.timestamps.min(), r.trajectory.timestamps.max()
    back = (rel.t1 - start < 300.0) & (end - rel.t2 < 210.0)
    west = Relations(rel.t1[back], rel.t2[back], rel.x[back], rel.y[back], rel.yaw[back])
    w = metrics.relations_error(r.trajectory, west)
    print(f"west corridor's return: {w['trans_abs_mean']:.3f} m over {w['n']} relations")
    assert w["n"] == 55 and w["trans_abs_mean"] < 0.6, w
