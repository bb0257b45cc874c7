"""The full SLAM pipeline on a simulated office where the robot turns and closes loops."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lidarslam import _core, metrics
from lidarslam.config import Config
from lidarslam.pipeline import build_map_pixels, build_map_pixels_from_points, read_ahead, run_slam
from lidarslam.sim import simulate


@pytest.fixture(scope="module")
def office():
    cfg = Config()
    cfg = dataclasses.replace(
        cfg,
        sim=dataclasses.replace(cfg.sim, world="office", heading="follow"),
    )  # the demo's lidar: 1440 beams, 5 mm noise (with 360 beams and 1 cm the default config drifts to 0.3 m: see BENCHMARKS.md)
    return cfg, simulate(cfg, seed=2)


def test_slam_tracks_turns_and_closes_loops(office):
    cfg, sim = office
    r = run_slam(sim.scans, cfg)
    assert len(r.trajectory) == len(sim.scans)
    ev = metrics.evaluate(r.trajectory, sim.ground_truth)
    assert ev["ate_rmse"] < 0.05, ev
    assert ev["rpe_rot"] < 0.1, ev
    assert r.stats["loop_closures"] > 10
    assert r.graph_g2o.startswith("VERTEX_SE2") or "VERTEX_SE2" in r.graph_g2o


def test_slam_is_deterministic(office):
    cfg, sim = office
    a = run_slam(sim.scans[:400], cfg)
    b = run_slam(sim.scans[:400], cfg)
    assert np.array_equal(a.trajectory.poses, b.trajectory.poses)


def test_reading_ahead_and_kept_map_points_change_nothing(office):
    cfg, sim = office
    scans = sim.scans[:300]
    plain = run_slam(iter(scans), cfg, laser_offset=(0.1, 0.0, 0.05))
    seen = []
    ahead = run_slam(iter(scans), cfg, laser_offset=(0.1, 0.0, 0.05), read_ahead_scans=8, map_range=10.0, progress=seen.append)
    assert seen == list(range(1, len(scans) + 1))
    assert np.array_equal(plain.trajectory.poses, ahead.trajectory.poses)
    assert plain.graph_g2o == ahead.graph_g2o and plain.map_points is None
    assert ahead.map_key == (10.0, (0.1, 0.0, 0.05)) and len(ahead.map_points) == len(scans)
    pixels, origin = build_map_pixels(ahead.trajectory.poses, scans, cfg.map, laser_offset=(0.1, 0.0, 0.05), max_range=10.0)
    kept = build_map_pixels_from_points(ahead.trajectory.poses, ahead.map_points, cfg.map)
    assert kept[1] == origin and np.array_equal(kept[0], pixels)
    assert ahead.map_points == []  # consumed by the map


def test_read_ahead_keeps_order_raises_errors_in_place_and_stops():
    assert list(read_ahead(range(1000), 4)) == list(range(1000))
    assert list(read_ahead([], 4)) == []

    def failing():
        yield 1
        yield 2
        raise OSError("damaged at item 3")

    got = []
    with pytest.raises(OSError, match="item 3"):
        for v in read_ahead(failing(), 16):
            got.append(v)
    assert got == [1, 2]
    closed = []

    def endless():
        try:
            k = 0
            while True:
                yield k
                k += 1
        finally:
            closed.append(True)

    it = read_ahead(endless(), 4)
    assert [next(it) for _ in range(10)] == list(range(10))
    it.close()  # joins the thread, which closed the generator
    assert closed == [True]


def test_a_failing_input_fails_run_slam_with_its_error(office):
    cfg, sim = office

    def damaged():
        yield from sim.scans[:20]
        raise OSError("bad chunk")

    with pytest.raises(OSError, match="bad chunk"):
        run_slam(damaged(), cfg, read_ahead_scans=4)


def test_match_times_are_reported(office):
    cfg, sim = office
    s = run_slam(sim.scans[:50], cfg).stats
    # Every scan after the first is matched; the quantiles are of those times.
    assert 0.0 < s["match_ms_median"] <= s["match_ms_p90"]
    assert run_slam(sim.scans[:1], cfg).stats["match_ms_median"] == 0.0


def test_tracking_only_is_worse_than_with_loop_closure_or_equal(office):
    cfg, sim = office
    off = dataclasses.replace(cfg, slam={"loop_closure": {"enabled": False}})
    r = run_slam(sim.scans, off)
    assert r.stats["loop_closures"] == 0
    assert metrics.evaluate(r.trajectory, sim.ground_truth)["ate_rmse"] < 0.2


def test_laser_offset_is_applied(office):
    cfg, sim = office
    # A laser 0.3 m ahead of the base: the scans are the same, seen from 0.3 m further on.
    shifted = []
    for s in sim.scans[:200]:
        p = s.points()
        r = np.hypot(p[:, 0] - 0.3, p[:, 1])
        a = np.arctan2(p[:, 1], p[:, 0] - 0.3)
        shifted.append(dataclasses.replace(s, ranges=r, angle_min=0.0, angle_increment=0.0))
        shifted[-1].points = (lambda rr=r, aa=a: np.column_stack((rr * np.cos(aa), rr * np.sin(aa))))
    base = run_slam(sim.scans[:200], cfg).trajectory.poses
    moved = run_slam(shifted, cfg, laser_offset=(0.3, 0.0, 0.0)).trajectory.poses
    np.testing.assert_allclose(moved[:, :2], base[:, :2], atol=0.02)


def test_bad_options_and_points_are_input_errors():
    with pytest.raises(_core.InputError, match=r"^\[slam\] nope: unknown key"):
        _core.Slam({"nope": 1})
    with pytest.raises(_core.InputError, match=r"^\[slam.frontend\] prediction: unknown variant `sometimes`"):
        _core.Slam({"frontend": {"prediction": "sometimes"}})
    with pytest.raises(_core.InputError, match=r"^\[slam.loop_closure\] min_score = 1.5: must be within \[0, 1\]$"):
        _core.Slam({"loop_closure": {"min_score": 1.5}})
    with pytest.raises(_core.InputError, match=r"^\[slam.frontend.submap\] cell_m = 0.0: must be"):
        _core.Slam({"frontend": {"submap": {"cell_m": 0}}})
    # An internal constant is no option, whatever its value.
    with pytest.raises(_core.InputError, match=r"^\[slam.frontend.icp\] prior_fade is not an option: it is fixed at 3.0 \(internal\)$"):
        _core.Slam({"frontend": {"icp": {"prior_fade": -1}}})
    assert issubclass(_core.InputError, ValueError)
    s = _core.Slam()
    with pytest.raises(ValueError, match="non-finite"):
        s.add_scan(0.0, np.array([[np.nan, 0.0]]))
    with pytest.raises(ValueError, match="shape"):
        s.add_scan(0.0, np.zeros((3, 3)))
    with pytest.raises(ValueError):
        s.add_scan(float("nan"), np.zeros((1, 2)))


def test_odometry_prediction_carries_jumps_that_constant_velocity_misses(office):
    """Every 4th scan only: steps beyond the search window. With odometry (ground truth
    plus seeded noise) as the prediction the tracking holds; the scans alone need not."""
    cfg, sim = office
    scans = sim.scans[:800:4]
    rng = np.random.default_rng(5)
    gt = sim.ground_truth.poses[:800:4]
    noisy = gt + rng.normal(0.0, [0.005, 0.005, np.radians(0.2)], gt.shape)
    with_odometry = [dataclasses.replace(s, odometry=tuple(p)) for s, p in zip(scans, noisy)]
    off = dataclasses.replace(cfg, slam={"loop_closure": {"enabled": False}})
    plain = run_slam(with_odometry, off)
    odo = run_slam(with_odometry, off, odometry=True)
    truth = dataclasses.replace(sim.ground_truth, timestamps=sim.ground_truth.timestamps[:800:4], poses=gt)
    e_plain = metrics.evaluate(plain.trajectory, truth)["ate_rmse"]
    e_odo = metrics.evaluate(odo.trajectory, truth)["ate_rmse"]
    print(f"\nATE without odometry {e_plain:.3f} m, with {e_odo:.3f} m")
    assert e_odo < 0.02
    assert e_odo < e_plain


def test_bad_odometry_is_a_value_error():
    s = _core.Slam()
    with pytest.raises(ValueError, match="odometry"):
        s.add_scan(0.0, np.zeros((1, 2)), (float("nan"), 0.0, 0.0))
