"""The study's matchers through the bindings, tracking on a simulated run, and the map."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lidarslam import _core, metrics
from lidarslam.config import Config
from lidarslam.io.mapfile import probabilities_to_pixels
from lidarslam.pipeline import build_map, build_map_pixels, track
from lidarslam.sim import simulate


def _room_points(dx=0.0, dy=0.0, n=400, diagonal=True):
    t = np.linspace(0.0, 1.0, n, endpoint=False)
    walls = [
        np.column_stack((-3 + 6 * t, np.full(n, -2.0))),
        np.column_stack((-3 + 6 * t, np.full(n, 2.0))),
        np.column_stack((np.full(n, -3.0), -2 + 4 * t)),
        np.column_stack((np.full(n, 3.0), -2 + 4 * t)),
    ]
    if diagonal:
        walls.append(np.column_stack((0.7 + 0.3 * t, 0.5 + 0.9 * t)))
    return np.concatenate(walls) - [dx, dy]


@pytest.mark.parametrize("resolution", [20.0, 50.0, 100.0])
def test_pattern_recovers_known_displacement_within_one_cell(resolution):
    rng = np.random.default_rng(11)
    for _ in range(10):
        d = rng.uniform(-0.2, 0.2, 2)
        r = _core.pattern_match(_room_points(), _room_points(*d), resolution, 0.25)
        assert np.all(np.abs(np.array(r.pose[:2]) - d) <= 1.0 / resolution + 1e-12)


def test_pattern_fast_equals_naive_through_the_bindings():
    rng = np.random.default_rng(5)
    for _ in range(10):
        a = rng.uniform(-1, 1, (30, 2))
        b = rng.uniform(-1, 1, (25, 2))
        fast = _core.pattern_match(a, b, 10.0, 0.4)
        naive = _core.pattern_match(a, b, 10.0, 0.4, naive=True)
        assert (fast.pose, fast.score, fast.iterations) == (naive.pose, naive.score, naive.iterations)


def test_study_icp_recovers_a_small_displacement():
    # Points 6 cm / 4 cm apart: a shift under half the spacing pairs every point with its twin.
    d = np.array([0.013, -0.007])
    r = _core.study_icp(_room_points(n=100, diagonal=False), _room_points(*d, n=100, diagonal=False), 0.01, 5)
    np.testing.assert_allclose(r.pose[:2], d, atol=1e-9)


def test_bindings_reject_bad_arrays():
    good = _room_points()
    with pytest.raises(ValueError, match="shape"):
        _core.pattern_match(good[:, :1].copy(), good, 50.0, 0.1)
    with pytest.raises(ValueError, match="empty"):
        _core.pattern_match(np.zeros((0, 2)), good, 50.0, 0.1)
    with pytest.raises(ValueError, match="non-finite"):
        _core.study_icp(good, np.array([[np.nan, 0.0]]), 0.01, 5)
    with pytest.raises(ValueError, match="resolution"):
        _core.pattern_match(good, good, -1.0, 0.1)
    with pytest.raises(ValueError, match="offsets"):
        _core.occupancy_map(np.zeros((2, 3)), np.zeros((3, 2)), np.array([0, 5, 3]), 20.0, 1.0, 0.7, 0.4, 0.98)


def _small_run():
    cfg = Config()
    sim = simulate(cfg, seed=0)
    return cfg, sim


def test_tracking_a_simulated_run_is_accurate_and_deterministic():
    cfg, sim = _small_run()
    r1 = track(sim.scans, "pattern", cfg)
    r2 = track(sim.scans, "pattern", cfg)
    assert np.array_equal(r1.trajectory.poses, r2.trajectory.poses)
    assert len(r1.trajectory) == len(sim.scans)
    ev = metrics.evaluate(r1.trajectory, sim.ground_truth)
    # The study's pattern match at 50 cells/m on the default room: ATE well under a metre.
    assert ev["ate_rmse"] < 0.6, ev
    # The study's ICP tracks (it moves the right way) but far less precisely.
    ev_icp = metrics.evaluate(track(sim.scans, "study-icp", cfg).trajectory, sim.ground_truth)
    still = metrics.evaluate(dataclasses.replace(r1.trajectory, poses=np.zeros_like(r1.trajectory.poses)), sim.ground_truth)
    assert ev_icp["ate_rmse"] < still["ate_rmse"]
    assert ev["ate_rmse"] < ev_icp["ate_rmse"]


def test_map_shows_the_walls():
    cfg, sim = _small_run()
    probs, origin = build_map(sim.ground_truth.poses, sim.scans, cfg.map)
    res = cfg.map.cell_m

    def p_at(x, y):
        return probs[int((y - origin[1]) / res), int((x - origin[0]) / res)]

    assert p_at(5.0, 0.01) > 0.9  # bottom wall
    assert p_at(0.01, 7.0) > 0.9  # left wall
    assert p_at(10.0, 3.0) < 0.1  # the path is free
    assert np.isnan(probs[0, 0])  # outside the room: never seen


@pytest.mark.parametrize("resolution, every", [(0.05, 1), (0.005, 10)])
def test_map_pixels_in_bands_are_the_probabilities_pixels(resolution, every):
    cfg, sim = _small_run()
    mc = dataclasses.replace(cfg.map, cell_m=resolution)  # 0.005: 15 M cells, four bands
    poses, scans = sim.ground_truth.poses[::every], sim.scans[::every]
    pixels, origin = build_map_pixels(poses, scans, mc)
    probs, origin_p = build_map(poses, scans, mc)
    assert origin == origin_p and pixels.dtype == np.uint8
    np.testing.assert_array_equal(pixels, probabilities_to_pixels(probs))


def test_unknown_matcher_is_a_clear_error():
    cfg, sim = _small_run()
    with pytest.raises(ValueError, match="unknown matcher"):
        track(sim.scans[:3], "nope", cfg)
