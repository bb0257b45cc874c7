"""A kidnapping on a real log (skips when ../shared/data is absent): the Intel bag with
scans 6000-8999 cut out, the rest fed on as one run with its stamps continuing, so that
between two consecutive scans the robot is carried 26 m across the building and turned.

Tracked on from where it was carried from, the run gives 1.67 m and 13 degrees of
relations error (the map of the rest overlaid on the wrong place). The frontend must find
itself lost (`frontend/lost.rs`: a run of scans the map does not explain), start the map
afresh, and loop closure must tie the new map to the old one by the global search (every
older submap, however far the estimate puts it)."""

from __future__ import annotations

import dataclasses

import numpy as np

from lidarslam import metrics
from lidarslam.config import Config
from lidarslam.io import read_bag, read_relations
from lidarslam.pipeline import run_slam
from lidarslam.types import Trajectory

CUT = (6000, 9000)  # scans [6000, 9000) are not fed


def test_a_robot_carried_across_the_intel_lab_is_relocalized(shared_data):
    scans = list(read_bag(shared_data / "intel" / "intel.orig.bag"))
    head, tail = scans[: CUT[0]], scans[CUT[1] :]
    # No gap in time to give it away: the tail's stamps go on 0.1 s after the head's.
    shift = tail[0].timestamp - head[-1].timestamp - 0.1
    fed = head + [dataclasses.replace(s, timestamp=s.timestamp - shift) for s in tail]
    r = run_slam(fed, Config())
    # Scored on the scans' own stamps: a relation across the cut compares the two maps.
    stamps = np.array([s.timestamp for s in head + tail])
    relations = read_relations(shared_data / "intel" / "intel.relations")
    e = metrics.relations_error(Trajectory(stamps, r.trajectory.poses), relations)
    print(f"\nIntel kidnapped: {e['trans_abs_mean']:.4f} m, {e['rot_abs_mean']:.3f} deg, {e['n']} relations, {r.stats}")
    assert r.stats["lost"] == 1, r.stats
    assert r.stats["global_closures"] >= 1, r.stats
    assert e["n"] == 2156, e
    # Measured 0.018 m / 0.24 deg (the whole log: 0.016 m / 0.25 deg).
    assert e["trans_abs_mean"] < 0.025 and e["rot_abs_mean"] < 0.35, e
