"""Metrics: hand-computed ΔE, ATE, RPE, relations metric, association, SE(2) laws."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lidarslam.io.relations import Relations
from lidarslam.metrics import (
    AssociationError,
    at_offset,
    align,
    associate,
    ate,
    delta_e,
    evaluate,
    ms_per_scan_parts,
    relations_error,
    rpe,
    timing_stats,
)
from lidarslam.se2 import compose, inverse, relative, wrap_angle
from lidarslam.types import Trajectory


def random_poses(rng: np.random.Generator, n: int) -> np.ndarray:
    return np.column_stack(
        (rng.uniform(-20, 20, n), rng.uniform(-20, 20, n), rng.uniform(-math.pi, math.pi, n))
    )


# --- SE(2) -------------------------------------------------------------------


def test_se2_laws_on_random_poses():
    rng = np.random.default_rng(1)
    a, b, c = random_poses(rng, 50), random_poses(rng, 50), random_poses(rng, 50)
    ident = compose(a, inverse(a))
    np.testing.assert_allclose(ident, 0.0, atol=1e-12)
    lhs = compose(compose(a, b), c)
    rhs = compose(a, compose(b, c))
    np.testing.assert_allclose(lhs[:, :2], rhs[:, :2], atol=1e-9)
    np.testing.assert_allclose(wrap_angle(lhs[:, 2] - rhs[:, 2]), 0.0, atol=1e-12)
    rel = relative(a, b)
    back = compose(a, rel)
    np.testing.assert_allclose(back[:, :2], b[:, :2], atol=1e-9)
    np.testing.assert_allclose(wrap_angle(back[:, 2] - b[:, 2]), 0.0, atol=1e-12)


def test_compose_hand_case():
    # Robot at (1, 2) facing +y; one metre forward lands at (1, 3).
    np.testing.assert_allclose(compose([1.0, 2.0, math.pi / 2], [1.0, 0.0, 0.0]),
                               [1.0, 3.0, math.pi / 2], atol=1e-15)
    np.testing.assert_allclose(inverse([1.0, 0.0, math.pi / 2]), [0.0, 1.0, -math.pi / 2],
                               atol=1e-15)


def test_wrap_angle_range():
    w = wrap_angle(np.array([math.pi, -math.pi, 3 * math.pi, 0.5, -7.0]))
    assert np.all(w >= -math.pi) and np.all(w < math.pi)
    np.testing.assert_allclose(w[:2], [-math.pi, -math.pi])
    np.testing.assert_allclose(w[3], 0.5)
    np.testing.assert_allclose(w[4], -7.0 + 2 * math.pi)


# --- ΔE ----------------------------------------------------------------------


def test_delta_e_hand_computed_uses_absolute_errors():
    gt = np.zeros((4, 2))
    est = np.array([[1.0, 0.0], [-1.0, 0.0], [3.0, 2.0], [-3.0, -2.0]])
    # mean |x_err| = (1 + 1 + 3 + 3) / 4 = 2, mean |y_err| = (0 + 0 + 2 + 2) / 4 = 1
    assert delta_e(est, gt) == pytest.approx(math.sqrt(5.0), abs=1e-15)
    # signed means would be 0 here: the absolute errors must not cancel
    assert delta_e(est, gt) > 0


def test_delta_e_single_pair():
    assert delta_e(np.array([[3.0, 4.0]]), np.array([[0.0, 0.0]])) == pytest.approx(5.0)


# --- association --------------------------------------------------------------


def test_associate_with_time_offsets():
    gt = Trajectory(np.arange(10) * 0.1, np.zeros((10, 3)))
    # 0.005 s late, 0.015 s early, 0.05 off (no match), exactly on, after the end (no match)
    est = Trajectory([0.105, 0.285, 0.45, 0.7, 5.0], np.zeros((5, 3)))
    i_est, i_gt = associate(est, gt, max_dt=0.02)
    assert i_est.tolist() == [0, 1, 3]
    assert i_gt.tolist() == [1, 3, 7]


def test_associate_unsorted_ground_truth():
    gt = Trajectory([3.0, 1.0, 2.0], np.zeros((3, 3)))
    est = Trajectory([1.01, 2.99, 2.0], np.zeros((3, 3)))
    i_est, i_gt = associate(est, gt, max_dt=0.02)
    assert i_est.tolist() == [0, 1, 2]
    assert i_gt.tolist() == [1, 0, 2]


def test_nothing_associated_raises():
    gt = Trajectory([0.0, 1.0], np.zeros((2, 3)))
    est = Trajectory([10.0, 11.0], np.zeros((2, 3)))
    with pytest.raises(AssociationError, match="no estimated pose"):
        ate(est, gt)
    with pytest.raises(ValueError):  # AssociationError is also a ValueError
        evaluate(est, gt)


# --- ATE ---------------------------------------------------------------------


def _moved_copy(seed: int, n: int = 50) -> tuple[Trajectory, Trajectory]:
    rng = np.random.default_rng(seed)
    gt_poses = random_poses(rng, n)
    t = np.arange(n, dtype=float)
    offset = np.array([5.0, -3.0, 0.7])
    est_poses = compose(offset, gt_poses)  # the same trajectory in another frame
    return Trajectory(t, est_poses), Trajectory(t, gt_poses)


@pytest.mark.parametrize("method", ["first", "se2"])
def test_ate_of_rigidly_moved_copy_is_zero(method):
    est, gt = _moved_copy(2)
    res = ate(est, gt, align=method)
    assert res["ate_rmse"] < 1e-9
    assert res["ate_max"] < 1e-9


def test_ate_none_sees_the_offset():
    n = 5
    gt = Trajectory(np.arange(n), np.zeros((n, 3)))
    est = Trajectory(np.arange(n), np.tile([3.0, 4.0, 0.0], (n, 1)))
    res = ate(est, gt, align="none")
    assert res["ate_rmse"] == pytest.approx(5.0)
    assert res["ate_mean"] == pytest.approx(5.0)


def test_ate_first_hand_case():
    # gt: along x; est: same start, second pose 1 m off in y, third 2 m off
    gt = Trajectory([0, 1, 2], [[0, 0, 0], [1, 0, 0], [2, 0, 0]])
    est = Trajectory([0, 1, 2], [[0, 0, 0], [1, 1, 0], [2, 2, 0]])
    res = ate(est, gt, align="first")
    assert res["ate_rmse"] == pytest.approx(math.sqrt((0 + 1 + 4) / 3))
    assert res["ate_mean"] == pytest.approx(1.0)
    assert res["ate_max"] == pytest.approx(2.0)


def test_se2_alignment_is_least_squares():
    rng = np.random.default_rng(3)
    gt = random_poses(rng, 200)
    noisy = gt.copy()
    noisy[:, :2] += rng.normal(0, 0.05, (200, 2))
    est = compose(np.array([1.0, 2.0, -1.2]), noisy)
    a = align(est, gt, "se2")
    rmse = np.sqrt(np.mean(np.sum((a[:, :2] - gt[:, :2]) ** 2, axis=1)))
    # perturbing the fitted alignment can only make it worse
    for d in ([0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.001]):
        b = compose(np.array(d), a)
        assert np.sqrt(np.mean(np.sum((b[:, :2] - gt[:, :2]) ** 2, axis=1))) > rmse
    assert rmse < 0.1


def test_bad_alignment_name():
    est, gt = _moved_copy(4, 3)
    with pytest.raises(ValueError, match="alignment"):
        ate(est, gt, align="sim3")


# --- RPE ---------------------------------------------------------------------


def test_rpe_of_moved_copy_is_zero():
    est, gt = _moved_copy(5)
    r = rpe(est, gt)
    assert r["rpe_trans"] < 1e-9 and r["rpe_rot"] < 1e-9
    assert r["rpe_pairs"] == 49


def test_rpe_known_perturbation():
    # gt moves 1 m along x per step; the estimate moves 1.1 m and turns 2 deg per step.
    n = 6
    gt_p = np.column_stack((np.arange(n, dtype=float), np.zeros(n), np.zeros(n)))
    step = np.array([1.1, 0.0, math.radians(2.0)])
    est_p = [np.zeros(3)]
    for _ in range(n - 1):
        est_p.append(compose(est_p[-1], step))
    est = Trajectory(np.arange(n), np.array(est_p))
    gt = Trajectory(np.arange(n), gt_p)
    r = rpe(est, gt, delta=1)
    # each step's error = inv([1,0,0]) * [1.1,0,2deg] = [0.1, 0, 2deg]
    assert r["rpe_trans"] == pytest.approx(0.1, abs=1e-12)
    assert r["rpe_rot"] == pytest.approx(2.0, abs=1e-9)
    assert r["rpe_pairs"] == n - 1
    r2 = rpe(est, gt, delta=2)
    # over two steps: est_rel = step*step, gt_rel = [2,0,0]
    e2 = relative(np.array([2.0, 0, 0]), compose(step, step))
    assert r2["rpe_trans"] == pytest.approx(math.hypot(e2[0], e2[1]), abs=1e-12)
    assert r2["rpe_rot"] == pytest.approx(4.0, abs=1e-9)


def test_rpe_wraps_angles():
    gt = Trajectory([0, 1], [[0, 0, math.pi - 0.01], [0, 0, -math.pi + 0.01]])
    est = Trajectory([0, 1], [[0, 0, 0.0], [0, 0, 0.02]])
    assert rpe(est, gt)["rpe_rot"] == pytest.approx(0.0, abs=1e-9)


# --- evaluate ---------------------------------------------------------------


def test_evaluate_keys_and_values():
    gt = Trajectory([0, 1, 2, 3], [[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]])
    # the estimate starts elsewhere (first alignment removes it), then drifts +y
    off = np.array([10.0, 10.0, math.pi / 2])
    est_local = np.array([[0, 0, 0], [1, 0.1, 0], [2, 0.2, 0], [3, 0.3, 0]], dtype=float)
    est = Trajectory([0.001, 1.0, 2.0, 9.0], compose(off, est_local))
    res = evaluate(est, gt)
    assert res["matched"] == 3 and res["unmatched"] == 1
    assert res["ate_rmse"] == pytest.approx(math.sqrt((0 + 0.01 + 0.04) / 3))
    assert res["delta_e"] == pytest.approx(0.1)  # mean|x| = 0, mean|y| = (0+0.1+0.2)/3
    assert res["rpe_trans"] == pytest.approx(0.1)
    assert res["rpe_rot"] == pytest.approx(0.0, abs=1e-9)


def test_evaluate_single_pose_has_nan_rpe():
    gt = Trajectory([0.0], [[0, 0, 0]])
    est = Trajectory([0.0], [[1, 1, 1]])
    res = evaluate(est, gt)
    assert res["ate_rmse"] == pytest.approx(0.0, abs=1e-12)
    assert math.isnan(res["rpe_trans"]) and math.isnan(res["rpe_rot"])


# --- relations (Kümmerle et al. 2009) ------------------------------------------


def test_relations_error_hand_case():
    est = Trajectory([0.0, 1.0, 2.0], [[0, 0, 0], [1, 0, math.pi / 2], [1, 1, math.pi / 2]])
    rel = Relations(
        t1=np.array([0.0, 1.0, 0.0, 5.0]),
        t2=np.array([1.0, 2.0, 2.0, 6.0]),  # the last one matches nothing
        x=np.array([1.0, 1.0, 1.0, 0.0]),
        y=np.array([0.1, 0.0, 1.0, 0.0]),
        yaw=np.array([math.pi / 2, math.radians(3.0), math.pi / 2 - math.radians(1.0), 0.0]),
    )
    res = relations_error(est, rel)
    # est relative poses: 0->1 = (1, 0, 90deg); 1->2 = (1, 0, 0); 0->2 = (1, 1, 90deg)
    trans = np.array([0.1, 0.0, 0.0])
    rot = np.array([0.0, 3.0, 1.0])
    assert res["n"] == 3 and res["unmatched"] == 1
    assert res["trans_abs_mean"] == pytest.approx(trans.mean())
    assert res["trans_abs_std"] == pytest.approx(trans.std())
    assert res["trans_sq_mean"] == pytest.approx((trans**2).mean())
    assert res["trans_sq_std"] == pytest.approx((trans**2).std())
    assert res["rot_abs_mean"] == pytest.approx(rot.mean())
    assert res["rot_abs_std"] == pytest.approx(rot.std())
    assert res["rot_sq_mean"] == pytest.approx((rot**2).mean())
    assert res["rot_sq_std"] == pytest.approx((rot**2).std())


def test_relations_translation_error_is_frame_independent():
    # |t_est - t_rel| equals the translation norm of inv(rel) * est_rel
    rng = np.random.default_rng(6)
    a, b = random_poses(rng, 30), random_poses(rng, 30)
    est = Trajectory(np.arange(60, dtype=float), np.vstack((a, b)))
    true_rel = relative(a, b)
    rel_p = compose(true_rel, np.column_stack((rng.normal(0, 0.1, (30, 2)), rng.normal(0, 0.05, 30))))
    rel = Relations(np.arange(30.0), np.arange(30.0) + 30, rel_p[:, 0], rel_p[:, 1], rel_p[:, 2])
    res = relations_error(est, rel)
    err = relative(rel_p, true_rel)
    assert res["trans_abs_mean"] == pytest.approx(np.hypot(err[:, 0], err[:, 1]).mean())
    assert res["rot_abs_mean"] == pytest.approx(np.degrees(np.abs(err[:, 2])).mean())


def test_relations_nothing_matched():
    est = Trajectory([0.0, 1.0], np.zeros((2, 3)))
    rel = Relations(np.array([100.0]), np.array([101.0]), np.zeros(1), np.zeros(1), np.zeros(1))
    with pytest.raises(AssociationError, match="none of the 1 relations"):
        relations_error(est, rel)


# --- timing -------------------------------------------------------------------


def test_timing_stats():
    s = np.arange(1, 21) / 1000.0  # 1..20 ms
    res = timing_stats(s)
    assert res["ms_per_scan_mean"] == pytest.approx(10.5)
    assert res["ms_per_scan_median"] == pytest.approx(10.5)  # between 10 and 11
    assert res["ms_per_scan_p95"] == pytest.approx(19.05)  # linear: 1 + 0.95 * 19
    with pytest.raises(ValueError):
        timing_stats([])


def test_ms_per_scan_parts():
    s = np.arange(1, 11) / 1000.0  # 1..10 ms
    assert ms_per_scan_parts(s, 4) == pytest.approx([2.0, 5.0, 7.5, 9.5])  # 3, 3, 2, 2 scans
    assert ms_per_scan_parts(s, 1) == pytest.approx([5.5])
    assert ms_per_scan_parts(s, 10) == pytest.approx(list(range(1, 11)))
    with pytest.raises(ValueError):
        ms_per_scan_parts(s, 11)
    with pytest.raises(ValueError):
        ms_per_scan_parts(s, 0)


def test_at_offset_is_the_mounted_frame():
    traj = Trajectory(np.array([1.0, 2.0]), np.array([[0.0, 0.0, 0.0], [1.0, 2.0, np.pi / 2]]))
    laser = at_offset(traj, (0.2, 0.0, 0.1))
    np.testing.assert_allclose(laser.poses, [[0.2, 0.0, 0.1], [1.0, 2.2, np.pi / 2 + 0.1]], atol=1e-12)
    np.testing.assert_array_equal(laser.timestamps, traj.timestamps)
