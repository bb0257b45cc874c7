"""Sparse logs, tracked by the default config: corrected CARMEN logs (scans about a metre
and tens of degrees apart) end to end, ATE against their reference poses (skips when
../shared/data is absent). Their default-config error before the frontend recognised
sparse logs (`frontend/regime.rs`) was 13.4 m (fr101), 18.4 m (belgioioso) and 17.4 m
(fhw): the maps were noise. fhw stayed at 9.8 m while the first moved scan decided the
regime (its first steps, tracked too short, made it look dense); it is here for that.

These logs are chaotic: ranges perturbed by 1e-9 move belgioioso between 0.11 and 0.64 m
and fhw between 0.18 and 10.9 m (BENCHMARKS.md, "The sparse logs' spread"). The runs here
are the unperturbed ones, deterministic; a change that moves one of them past its bound
is to be measured on the perturbed runs too (`corrected_benchmark.py --perturb SEED`).
The step-wide prior and the wide steps on every scan of a known sparse log (twenty-first
session, BENCHMARKS.md "Sparse logs: a step-wide prior") moved fhw from 0.175 to 0.273 m
(its seed 1 from 10.9 to 8.9 m), fr101 from 0.072 to 0.046 m and belgioioso from 0.641 to
0.124 m; the bounds follow."""

from __future__ import annotations

import pytest

from lidarslam import metrics
from lidarslam.config import Config
from lidarslam.io import read_carmen, read_carmen_poses
from lidarslam.pipeline import run_slam

# Bounds about 25% above what the default config measured (deterministic); `pytest -s`
# prints the figures.
SPARSE_LOGS = {
    # log: (ATE RMSE bound m, measured m)
    "fr101/freiburg-101-corrected.log.gz": (0.06, 0.046),
    "belgioioso/belgioioso-corrected.log.gz": (0.16, 0.124),
    "fhw/fhw-corrected.log.gz": (0.34, 0.273),
}


@pytest.mark.parametrize("log", list(SPARSE_LOGS))
def test_a_sparse_log_is_tracked_by_default(shared_data, log):
    path = shared_data / log
    scans = list(read_carmen(path))
    reference = read_carmen_poses(path).poses
    r = run_slam(scans, Config())
    # One laser line, one scan, one reference pose: paired by order (the logs' stamps
    # are rebased), SE(2)-aligned.
    aligned = metrics.align(r.trajectory.poses, reference, "se2")
    rmse = metrics._ate_of(aligned, reference)["ate_rmse"]
    print(f"\n{log}: ATE RMSE {rmse:.4f} m, {r.stats['wide_matches']} wide matches")
    assert r.stats["wide_searches"] > 0, "the sparse log was not recognised"
    assert rmse < SPARSE_LOGS[log][0], rmse


def test_a_dense_bag_kept_at_every_5th_scan_is_tracked(shared_data):
    """Intel's bag at every 5th scan: 25 cm steps, and turns of up to 35 degrees between
    kept scans, a tenth of them beyond half the retry window. Its median step and
    prediction error stay below the regime's bars, so without the turn test the frontend
    calls it dense and misses its fast turns (0.47 m); with it, 0.10 m. Since the wide
    steps run on every scan of a known sparse log, this unperturbed run is the worst of
    three (0.338 m, 3.02 deg; with the ranges perturbed by 1e-9, 0.093 and 0.094 m, where
    the three were 0.10-0.22 m before): the bound is 25 % above it, still below the 0.47 m
    of a frontend without the turn test."""
    import itertools

    from lidarslam.io import read_bag, read_relations

    bag = read_bag(shared_data / "intel" / "intel.orig.bag")
    r = run_slam(itertools.islice(bag, 0, None, 5), Config())
    e = metrics.relations_error(r.trajectory, read_relations(shared_data / "intel" / "intel.relations"))
    print(f"\nIntel every 5th scan: {e['trans_abs_mean']:.4f} m, {e['rot_abs_mean']:.3f} deg, {e['n']} relations")
    assert r.stats["wide_searches"] > 0, "the sparse version was not recognised"
    assert e["n"] == 456, e
    assert e["trans_abs_mean"] < 0.42 and e["rot_abs_mean"] < 3.8, e

