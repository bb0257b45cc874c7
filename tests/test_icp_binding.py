"""The point-to-line ICP binding (`_core.icp_match`, `_core.IcpTarget`): seeded recovery of
known offsets on simulated scans of the study's room, and bad input raising ValueError."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lidarslam import _core
from lidarslam.sim.world import room

BEAMS = 720  # 0.5 degree over 360 degrees


def _scan(pose: tuple[float, float, float]) -> np.ndarray:
    """Points (N, 2) in the sensor frame of a noise-free 360-degree scan from ``pose``."""
    w = room()
    angles = np.linspace(-math.pi, math.pi, BEAMS, endpoint=False)
    r = _core.cast_rays(w.segment_array(), w.circle_array(), np.array([pose]), angles, 20.0)[0]
    ok = np.isfinite(r)
    return np.column_stack((r[ok] * np.cos(angles[ok]), r[ok] * np.sin(angles[ok])))


ORIGIN = (10.0, 3.5, 0.2)  # in the room, off the grid axes


def _relative(pose: tuple[float, float, float]) -> tuple[float, float, float]:
    """``pose`` (world) in the frame of ORIGIN."""
    x0, y0, t0 = ORIGIN
    dx, dy = pose[0] - x0, pose[1] - y0
    c, s = math.cos(t0), math.sin(t0)
    return (c * dx + s * dy, -s * dx + c * dy, math.remainder(pose[2] - t0, math.tau))


def test_recovers_twenty_seeded_offsets():
    # New samples of the same walls from each true pose, identity as the initial guess.
    # Tolerance: 2 mm and 0.05 degrees (line fits to 5 samples of the circles and corners
    # leave up to 1.0 mm here; the median is 0.3 mm).
    rng = np.random.default_rng(21)
    target_points = _scan(ORIGIN)
    target = _core.IcpTarget(target_points)
    assert len(target) == len(target_points)
    for case in range(20):
        d = rng.uniform(-0.25, 0.25, 2)
        world = (ORIGIN[0] + d[0], ORIGIN[1] + d[1], ORIGIN[2] + math.radians(rng.uniform(-6.0, 6.0)))
        truth = _relative(world)
        scan = _scan(world)
        for tgt in (target, target_points):  # a prebuilt target and points give the same result
            r = _core.icp_match(tgt, scan, (0.0, 0.0, 0.0))
            ex, ey = r.pose[0] - truth[0], r.pose[1] - truth[1]
            et = math.remainder(r.pose[2] - truth[2], math.tau)
            assert math.hypot(ex, ey) < 2e-3 and abs(et) < math.radians(0.05), (case, r, truth)
            assert r.converged and r.score > 0.9, (case, r)
            assert r.covariance is not None and all(r.covariance[i][i] > 0.0 for i in range(3))


def test_prebuilt_target_equals_points_target():
    scan = _scan((ORIGIN[0] + 0.1, ORIGIN[1] - 0.05, ORIGIN[2] + 0.03))
    a = _core.icp_match(_core.IcpTarget(_scan(ORIGIN), neighbours=7), scan, neighbours=99)  # ignored: prebuilt
    b = _core.icp_match(_scan(ORIGIN), scan, neighbours=7)
    assert (a.pose, a.score, a.iterations, a.converged) == (b.pose, b.score, b.iterations, b.converged)


def test_scan_ordered_target_matches_as_a_shuffled_one():
    # A scan in sensor order is searched along the scan, the same points shuffled in a
    # k-d tree: the same result (exactly, barring equal distances, which break ties by
    # index; the simulated ranges have none).
    points = _scan(ORIGIN)
    order = np.random.default_rng(5).permutation(len(points))
    ordered, shuffled = _core.IcpTarget(points), _core.IcpTarget(points[order])
    assert ordered.scan_ordered and not shuffled.scan_ordered
    assert _core.IcpTarget(np.ascontiguousarray(points[::-1])).scan_ordered  # clockwise
    for dx in (0.0, 0.1, -0.2):
        scan = _scan((ORIGIN[0] + dx, ORIGIN[1] + 0.05, ORIGIN[2] - 0.04))
        a, b = _core.icp_match(ordered, scan), _core.icp_match(shuffled, scan)
        assert (a.pose, a.score, a.iterations, a.converged) == (b.pose, b.score, b.iterations, b.converged)


def test_point_to_point_and_kernels_run():
    target, scan = _scan(ORIGIN), _scan((ORIGIN[0] + 0.05, ORIGIN[1], ORIGIN[2]))
    truth = _relative((ORIGIN[0] + 0.05, ORIGIN[1], ORIGIN[2]))
    for metric in ("point_to_line", "point_to_point"):
        for kernel in ("cauchy", "huber", "none"):
            r = _core.icp_match(target, scan, metric=metric, kernel=kernel, kernel_scale_m=0.1)
            assert math.hypot(r.pose[0] - truth[0], r.pose[1] - truth[1]) < 0.02, (metric, kernel, r)


def test_bad_input_raises_value_error():
    good = _scan(ORIGIN)
    cases = [
        (lambda: _core.icp_match(np.zeros((5, 3)), good), "target_points must have shape"),
        (lambda: _core.icp_match(good, np.zeros((5, 3))), "scan_points must have shape"),
        (lambda: _core.icp_match(good, np.zeros((0, 2))), "empty scan"),
        (lambda: _core.icp_match(np.zeros((0, 2)), good), "empty scan"),
        (lambda: _core.icp_match(good, good, (math.nan, 0.0, 0.0)), "initial must be finite"),
        (lambda: _core.icp_match(good, good + [math.inf, 0.0]), "non-finite"),
        (lambda: _core.icp_match(good, good, metric="plane"), "metric: unknown variant `plane`"),
        (lambda: _core.icp_match(good, good, kernel="tukey"), "kernel: unknown variant `tukey`"),
        (lambda: _core.icp_match(good, good, kernel_scale_m=0.0), "kernel_scale_m = 0.0"),
        (lambda: _core.icp_match(good, good, max_correspondence_m=-1.0), "max_correspondence_m = -1.0"),
        (lambda: _core.icp_match(good, good, prior_translation=-1.0), "prior_translation = -1.0"),
        (lambda: _core.icp_match(good, good, nope=1.0), "nope: unknown key"),
        (lambda: _core.icp_match(good, good, neighbours=1), "neighbours"),
        (lambda: _core.IcpTarget(np.zeros((4, 1))), "target_points must have shape"),
    ]
    for call, message in cases:
        with pytest.raises(ValueError, match=message):
            call()
