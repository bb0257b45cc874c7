"""Trajectory accuracy and runtime metrics.

- ΔE, the study's equation (2): ``sqrt(mean(|x_err|)^2 + mean(|y_err|)^2)``.
- ATE: RMSE of position errors after aligning the estimate to the ground truth
  (``first``: make the first matched poses coincide; ``se2``: least-squares rigid
  2-D fit, Kabsch/Umeyama without scale; ``none``).
- RPE: error of the relative motion over ``delta`` matched steps.
- The relations metric of Kümmerle et al., "On measuring the accuracy of SLAM
  algorithms", Autonomous Robots 27(4), 2009: errors of relative poses between
  scan pairs, against hand-checked relations.

Poses are matched by timestamp (nearest neighbour within ``max_dt`` seconds).
"""

from __future__ import annotations

import numpy as np

from lidarslam.errors import InputError
from lidarslam.io.relations import Relations
from lidarslam.se2 import compose, inverse, relative, wrap_angle
from lidarslam.types import Trajectory

ALIGNMENTS = ("first", "se2", "none")


class AssociationError(InputError, ValueError):
    """Nothing (or too little) could be matched between two trajectories by time."""


def nearest_indices(query: np.ndarray, stamps: np.ndarray, max_dt: float) -> np.ndarray:
    """For each ``query`` time, the index of the nearest of ``stamps`` within ``max_dt``
    (inclusive), or -1. ``stamps`` need not be sorted; ties go to the earlier stamp."""
    q = np.asarray(query, dtype=np.float64).reshape(-1)
    s = np.asarray(stamps, dtype=np.float64).reshape(-1)
    if len(s) == 0 or len(q) == 0:
        return np.full(len(q), -1, dtype=np.int64)
    order = np.argsort(s, kind="stable")
    ss = s[order]
    right = np.clip(np.searchsorted(ss, q, side="left"), 0, len(ss) - 1)
    left = np.clip(right - 1, 0, len(ss) - 1)
    d_left = np.abs(q - ss[left])
    d_right = np.abs(ss[right] - q)
    pick = np.where(d_left <= d_right, left, right)
    dt = np.minimum(d_left, d_right)
    out = order[pick].astype(np.int64)
    out[~(dt <= max_dt)] = -1
    return out


def associate(
    est: Trajectory, gt: Trajectory, max_dt: float = 0.02
) -> tuple[np.ndarray, np.ndarray]:
    """Match each estimated pose to the ground-truth pose nearest in time (within ``max_dt``).

    Returns index arrays ``(i_est, i_gt)`` of equal length, in the order of ``est``;
    estimated poses without a match are left out.
    """
    j = nearest_indices(est.timestamps, gt.timestamps, max_dt)
    i_est = np.flatnonzero(j >= 0)
    return i_est, j[i_est]


def _shared_stamps(stamps: np.ndarray, picked: np.ndarray) -> int:
    """How many of the poses ``picked`` share their stamp with another pose of ``stamps``."""
    values, counts = np.unique(stamps, return_counts=True)
    shared = values[counts > 1]
    return int(np.isin(stamps[picked], shared).sum()) if len(shared) else 0


def _matched(est: Trajectory, gt: Trajectory, max_dt: float) -> tuple[np.ndarray, np.ndarray]:
    i_est, i_gt = associate(est, gt, max_dt)
    if len(i_est) == 0:
        raise AssociationError(
            f"no estimated pose is within {max_dt} s of a ground-truth timestamp "
            f"(estimate {len(est)} poses, ground truth {len(gt)}); are both from the same log?"
        )
    # Poses that share a stamp cannot be told apart by time: matching them would pair
    # poses arbitrarily (a log with every stamp 0 pairs every estimate with one pose).
    for what, traj, picked in (("estimated", est, i_est), ("ground-truth", gt, i_gt)):
        n = _shared_stamps(traj.timestamps, np.unique(picked))
        if n:
            raise AssociationError(
                f"matching by time is ambiguous: {n} matched {what} poses share their stamp with another "
                "pose of the same trajectory (is every stamp of the log equal?)"
            )
    return est.poses[i_est], gt.poses[i_gt]


def delta_e(est_xy: np.ndarray, gt_xy: np.ndarray) -> float:
    """The study's equation (2): ``sqrt(mean(|x_err|)^2 + mean(|y_err|)^2)`` in metres.

    The means are of ABSOLUTE errors: with signed errors, drift one way and drift
    back would cancel and a bad trajectory could score 0.
    """
    e = np.asarray(est_xy, dtype=np.float64)[:, :2] - np.asarray(gt_xy, dtype=np.float64)[:, :2]
    if len(e) == 0:
        raise ValueError("delta_e needs at least one pose pair")
    mx, my = np.mean(np.abs(e), axis=0)
    return float(np.hypot(mx, my))


def align(est_poses: np.ndarray, gt_poses: np.ndarray, method: str = "first") -> np.ndarray:
    """Return ``est_poses`` (N, 3) moved rigidly onto ``gt_poses`` (matched pairs)."""
    est = np.asarray(est_poses, dtype=np.float64).reshape(-1, 3)
    gt = np.asarray(gt_poses, dtype=np.float64).reshape(-1, 3)
    if method == "none":
        return est.copy()
    if method == "first":
        t = compose(gt[0], inverse(est[0]))
        return compose(t, est)
    if method == "se2":
        # Equation: R, t = argmin sum |R p_i + t - q_i|^2 (Kabsch, no scale).
        mp, mq = est[:, :2].mean(axis=0), gt[:, :2].mean(axis=0)
        h = (est[:, :2] - mp).T @ (gt[:, :2] - mq)
        theta = float(np.arctan2(h[0, 1] - h[1, 0], h[0, 0] + h[1, 1]))
        c, s = np.cos(theta), np.sin(theta)
        tx = mq[0] - (c * mp[0] - s * mp[1])
        ty = mq[1] - (s * mp[0] + c * mp[1])
        return compose(np.array([tx, ty, theta]), est)
    raise ValueError(f"alignment must be one of {ALIGNMENTS}, got {method!r}")


_align = align  # `ate` has a parameter named `align`


def _ate_of(aligned: np.ndarray, gt: np.ndarray) -> dict[str, float]:
    err = np.hypot(aligned[:, 0] - gt[:, 0], aligned[:, 1] - gt[:, 1])
    return {
        "ate_rmse": float(np.sqrt(np.mean(err**2))),
        "ate_mean": float(np.mean(err)),
        "ate_max": float(np.max(err)),
    }


def ate(
    est: Trajectory, gt: Trajectory, align: str = "first", max_dt: float = 0.02
) -> dict[str, float]:
    """Absolute trajectory error (metres): ``ate_rmse``, ``ate_mean``, ``ate_max``."""
    e, g = _matched(est, gt, max_dt)
    return _ate_of(_align(e, g, align), g)



def _rpe_of(e: np.ndarray, g: np.ndarray, delta: int) -> dict[str, float]:
    if delta < 1:
        raise ValueError(f"delta must be >= 1, got {delta}")
    if len(e) <= delta:
        return {"rpe_trans": float("nan"), "rpe_rot": float("nan"), "rpe_pairs": 0}
    d_est = relative(e[:-delta], e[delta:])
    d_gt = relative(g[:-delta], g[delta:])
    err = relative(d_gt, d_est)
    return {
        "rpe_trans": float(np.sqrt(np.mean(err[:, 0] ** 2 + err[:, 1] ** 2))),
        "rpe_rot": float(np.degrees(np.sqrt(np.mean(wrap_angle(err[:, 2]) ** 2)))),
        "rpe_pairs": int(len(err)),
    }


def rpe(
    est: Trajectory, gt: Trajectory, delta: int = 1, max_dt: float = 0.02
) -> dict[str, float]:
    """Relative pose error over matched poses ``k`` and ``k + delta``.

    The error of a pair is ``inv(gt_k^-1 gt_k+d) * (est_k^-1 est_k+d)``;
    ``rpe_trans`` is the RMSE of its translation (m), ``rpe_rot`` the RMSE of its
    angle (degrees, wrapped to [-180, 180)), ``rpe_pairs`` the pair count. With
    fewer than ``delta + 1`` matched poses both are NaN.
    """
    e, g = _matched(est, gt, max_dt)
    return _rpe_of(e, g, delta)


def timing_stats(seconds_per_scan: np.ndarray) -> dict[str, float]:
    """Mean, median and 95th percentile (linear interpolation) of per-scan times, in ms."""
    s = np.asarray(seconds_per_scan, dtype=np.float64).reshape(-1)
    if len(s) == 0:
        raise ValueError("no timings")
    ms = 1000.0 * s
    return {
        "ms_per_scan_mean": float(np.mean(ms)),
        "ms_per_scan_median": float(np.median(ms)),
        "ms_per_scan_p95": float(np.percentile(ms, 95)),
    }


def ms_per_scan_parts(seconds_per_scan: np.ndarray, parts: int = 4) -> list[float]:
    """Mean ms per scan in each of ``parts`` consecutive, equal (within one scan) parts
    of the run, in order: does the cost per scan grow as the map grows?"""
    s = np.asarray(seconds_per_scan, dtype=np.float64).reshape(-1)
    if parts < 1 or len(s) < parts:
        raise ValueError(f"{len(s)} timings cannot be split into {parts} parts")
    return [float(1000.0 * np.mean(c)) for c in np.array_split(s, parts)]


def evaluate(
    est: Trajectory, gt: Trajectory, max_dt: float = 0.02, delta: int = 1, align: str = "first"
) -> dict[str, float]:
    """Ground-truth evaluation: ``ate_rmse``, ``ate_mean``, ``ate_max``, ``delta_e``,
    ``rpe_trans``, ``rpe_rot`` (NaN for a single matched pose), ``matched``, ``unmatched``.

    ATE and ΔE use the ``align`` alignment (:data:`ALIGNMENTS`): by default "first", the
    first matched poses made to coincide (how an odometry-free run starts: at the origin,
    where the ground truth has its own start pose; evo's ``--align_origin``); "se2" is the
    least-squares rigid fit (evo's ``--align``), "none" compares the poses as they are.
    RPE does not depend on the alignment.
    """
    e, g = _matched(est, gt, max_dt)
    aligned = _align(e, g, align)
    out: dict[str, float] = dict(_ate_of(aligned, g))
    out["delta_e"] = delta_e(aligned[:, :2], g[:, :2])
    r = _rpe_of(e, g, delta)
    out["rpe_trans"], out["rpe_rot"] = r["rpe_trans"], r["rpe_rot"]
    out["matched"] = int(len(e))
    out["unmatched"] = int(len(est) - len(e))
    return out


def at_offset(traj: Trajectory, offset: tuple[float, float, float]) -> Trajectory:
    """The trajectory of a frame mounted at ``offset`` (x, y, yaw in the robot frame) on
    the robot whose poses ``traj`` holds: ``P_i * offset``. Relations files are of the
    laser's poses for some logs (Freiburg 079: see BENCHMARKS.md), while ``run`` writes
    the robot base's."""
    return Trajectory(traj.timestamps.copy(), compose(traj.poses, np.asarray(offset, dtype=np.float64)))


def relations_error(est: Trajectory, rel: Relations, max_dt: float = 0.01) -> dict[str, float]:
    """The Kümmerle et al. (2009) relations metric.

    For relation k the estimated relative pose is ``inv(P(t1)) * P(t2)`` with P the
    estimated pose nearest in time (within ``max_dt``; relations with an unmatched
    end are skipped and counted in ``unmatched``). Translational error: the norm of
    the difference of the relative translations (equal to the translation norm of
    ``inv(rel) * est_rel``); rotational error: ``|wrap(yaw_est - yaw_rel)|`` in degrees.
    Returns ``n``, ``unmatched``, ``trans_abs_mean``, ``trans_abs_std`` (m),
    ``trans_sq_mean``, ``trans_sq_std`` (m^2), ``rot_abs_mean``, ``rot_abs_std`` (deg),
    ``rot_sq_mean``, ``rot_sq_std`` (deg^2). Standard deviations are population ones
    (ddof = 0), as in the paper's tables.
    """
    j1 = nearest_indices(rel.t1, est.timestamps, max_dt)
    j2 = nearest_indices(rel.t2, est.timestamps, max_dt)
    ok = (j1 >= 0) & (j2 >= 0)
    n = int(np.count_nonzero(ok))
    if n == 0:
        raise AssociationError(
            f"none of the {len(rel)} relations has both timestamps within {max_dt} s of a "
            "trajectory timestamp; relations are stamped with the log's original scan times"
        )
    shared = _shared_stamps(est.timestamps, np.unique(np.concatenate([j1[ok], j2[ok]])))
    if shared:
        raise AssociationError(
            f"matching by time is ambiguous: {shared} matched poses share their stamp with another pose of the "
            "trajectory (is every stamp of the log equal?)"
        )
    est_rel = relative(est.poses[j1[ok]], est.poses[j2[ok]])
    trans = np.hypot(est_rel[:, 0] - rel.x[ok], est_rel[:, 1] - rel.y[ok])
    rot = np.degrees(np.abs(wrap_angle(est_rel[:, 2] - rel.yaw[ok])))
    return {
        "n": n,
        "unmatched": int(len(rel) - n),
        "trans_abs_mean": float(np.mean(trans)),
        "trans_abs_std": float(np.std(trans)),
        "trans_sq_mean": float(np.mean(trans**2)),
        "trans_sq_std": float(np.std(trans**2)),
        "rot_abs_mean": float(np.mean(rot)),
        "rot_abs_std": float(np.std(rot)),
        "rot_sq_mean": float(np.mean(rot**2)),
        "rot_sq_std": float(np.std(rot**2)),
    }
