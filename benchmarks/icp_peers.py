"""Our point-to-line ICP against the ICP of small_gicp and Open3D on consecutive Intel scans.

Every method aligns the same scan pairs from the same initial guess (identity), with
the same correspondence distance and iteration cap, on one thread. For each method it
reports the time per pair (building the target — k-d tree, normals or covariances —
plus matching, since each pair has a new target; and matching alone where the library
lets the two be separated) and the error per pair against a reference.

Data: the Intel Research Lab bag (``intel/intel.orig.bag`` in the shared data folder),
read with :func:`lidarslam.io.read_bag` (scans in sensor order) and turned into points
in the robot frame as the pipeline does (:func:`lidarslam.pipeline.base_points`, 30 m).
Pair k is (scan k = target, scan k + 1 = the scan matched against it).

References:

1. The relative pose of each consecutive pair in our full SLAM trajectory
   (``run_slam`` with the default ``Config()``, run once and cached under
   ``/tmp/lidarslam-icp-peers/`` by commit; or ``--reference TRAJ.tum``, matched by
   timestamp). Caveat: that trajectory was itself tracked with our point-to-line ICP
   (scan to submap, after a correlative search, then optimized with loop closures), so
   it favours a method that minimises the same metric.
2. Independent: the Intel relations file (Kümmerle et al. 2009), its relations between
   scans at most ``--relation-gap`` scans apart (local, about 0.35 m and 7 scans apart),
   matched directly from identity. Harder: these are several consecutive steps.

Methods (2D scans lifted to z = 0 for the 3D libraries; results projected to (x, y, yaw)):

- ``ours``: ``_core.icp_match`` point-to-line (Censi 2008), Cauchy kernel 0.05 m, target
  lines fitted to 5 neighbours; the core's tolerances (1e-5 m, 1e-5 rad) and also
  small_gicp's (1e-3 m, 0.1 deg). ``ours point-to-point`` is the same solver with the
  point-to-point metric.
- ``small_gicp`` (``small_gicp.align`` on preprocessed ``PointCloud`` + ``KdTree``, no
  downsampling, ``num_threads=1``): ``ICP`` (point-to-point); ``PLANE_ICP`` and ``GICP``
  with normals/covariances from 10 neighbours. At z = 0 the local covariance of scan
  points is flat in z, so the estimated normal is the z axis: PLANE_ICP then constrains
  nothing in the plane (it stays at the initial guess) and GICP's regularised
  covariances are isotropic in the plane (it reduces to point-to-point). The
  ``extruded`` variants give the library 2D-friendly geometry: the cloud is stacked at
  z = -5 cm, 0, +5 cm (three copies), so that each wall is a vertical plane whose normal
  lies in the scan plane (PLANE_ICP: target extruded, scan at z = 0; GICP: both).
- ``open3d`` (``o3d.pipelines.registration.registration_icp``):
  point-to-point; point-to-plane with normals estimated (20 neighbours) on the extruded
  target and set on its z = 0 copy. Open3D builds the target's k-d tree inside
  ``registration_icp``, so its "match only" time includes that tree.

One core: ours is single-threaded, small_gicp gets ``num_threads=1``, and the process is
pinned to one CPU (``os.sched_setaffinity``; Open3D otherwise uses a second thread).
All convergence criteria are each library's defaults (small_gicp: 1e-3 m and 0.1 deg;
Open3D: relative fitness and RMSE 1e-6) except the iteration cap (``--max-iterations``,
50 for all) and the correspondence distance (``--max-distance``, 0.5 m for all).
Timing is ``time.perf_counter`` around each call from Python, methods interleaved pair
by pair, garbage collector off; medians are the robust figure on a shared machine.

Install the peers with the ``bench`` extra: ``pip install -e ".[bench]"`` (small_gicp and
open3d from PyPI; Open3D's wheel needs the system's libusb, on Debian
``apt-get install libusb-1.0-0``). Run::

    python benchmarks/icp_peers.py [--data ../shared/data] [--pairs N] [--seed 0]
        [--reference TRAJ.tum] [--max-distance 0.5] [--max-iterations 50] [--only NAME]

``--pairs 0`` (default) uses every consecutive pair; ``--pairs N`` a seeded sample of N.
Prints Markdown tables (the ones in BENCHMARKS.md, section "ICP against peers").
"""

from __future__ import annotations

import os

# One core for every library: OpenMP and OpenBLAS are told so, and the process is pinned
# to one CPU before anything starts threads (Open3D's wheel runs its normal estimation and
# ICP loops on a second thread whatever OMP_NUM_THREADS says).
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"
if hasattr(os, "sched_setaffinity"):
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})

import argparse  # noqa: E402
import gc  # noqa: E402
import math  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from lidarslam import _core  # noqa: E402
from lidarslam.config import Config  # noqa: E402
from lidarslam.io import read_bag, read_relations, read_tum  # noqa: E402
from lidarslam.metrics import nearest_indices  # noqa: E402
from lidarslam.pipeline import base_points, run_slam  # noqa: E402
from lidarslam.se2 import relative, wrap_angle  # noqa: E402

BAG = "intel/intel.orig.bag"
RELATIONS = "intel/intel.relations"
MAX_RANGE = 30.0  # the pipeline's default [slam.frontend.submap] grid_range_m
NEIGHBOURS_SG = 10  # small_gicp normals / covariances (it needs at least 5)
NEIGHBOURS_O3D = 20
EXTRUDE = 0.05  # metres between the copies of an extruded cloud
CACHE = Path("/tmp/lidarslam-icp-peers")


@dataclass
class Method:
    """``prepare(target_points) -> prepared``; ``match(prepared, scan_points) -> (x, y, yaw)``.
    Points are (N, 2); each method lifts them itself, outside the timed calls."""

    name: str
    library: str
    prepare: Callable
    match: Callable
    lift: Callable[[np.ndarray], object] = lambda p: p  # untimed input conversion
    separable: bool = True  # is `match` free of target building?


def _z0(p: np.ndarray) -> np.ndarray:
    return np.column_stack((p, np.zeros(len(p))))


def _extruded(p: np.ndarray) -> np.ndarray:
    """Three copies at z = -EXTRUDE, 0, +EXTRUDE (the middle one is rows n..2n)."""
    z = np.repeat([-EXTRUDE, 0.0, EXTRUDE], len(p))
    return np.column_stack((np.tile(p, (3, 1)), z))


def _se2(t: np.ndarray) -> tuple[float, float, float]:
    return float(t[0, 3]), float(t[1, 3]), math.atan2(t[1, 0], t[0, 0])


def our_methods(d: float, iterations: int) -> list[Method]:
    def icp(**kw):
        return lambda target, scan: _core.icp_match(
            target, scan, max_correspondence_m=d, max_iterations=iterations, **kw
        ).pose

    build = lambda p: _core.IcpTarget(p)  # noqa: E731
    loose = dict(translation_tolerance_m=1e-3, rotation_tolerance_rad=math.radians(0.1))
    return [
        Method("ours point-to-line", "lidarslam", build, icp()),
        Method("ours point-to-line, small_gicp's tolerances", "lidarslam", build, icp(**loose)),
        Method("ours point-to-point", "lidarslam", build, icp(metric="point_to_point")),
    ]


def small_gicp_methods(d: float, iterations: int) -> list[Method]:
    import small_gicp as sg

    def prepare(kind: str):
        def f(points3):
            cloud = sg.PointCloud(points3)
            tree = sg.KdTree(cloud, num_threads=1)
            if kind == "PLANE_ICP":
                sg.estimate_normals(cloud, tree, num_neighbors=NEIGHBOURS_SG, num_threads=1)
            elif kind == "GICP":
                sg.estimate_covariances(cloud, tree, num_neighbors=NEIGHBOURS_SG, num_threads=1)
            return cloud, tree

        return f

    def match(kind: str):
        def f(prepared, points3):
            cloud, tree = prepared
            source = sg.PointCloud(points3)
            if kind == "GICP":
                sg.estimate_covariances(source, None, num_neighbors=NEIGHBOURS_SG, num_threads=1)
            r = sg.align(
                cloud,
                source,
                tree,
                registration_type=kind,
                max_correspondence_m=d,
                num_threads=1,
                max_iterations=iterations,
            )
            return _se2(r.T_target_source)

        return f

    pair = lambda lt, ls: lambda p: (lt(p), ls(p))  # noqa: E731  (target lift, scan lift)
    return [
        Method("small_gicp ICP", "small_gicp", prepare("ICP"), match("ICP"), _z0),
        Method("small_gicp PLANE_ICP (z = 0)", "small_gicp", prepare("PLANE_ICP"), match("PLANE_ICP"), _z0),
        Method(
            "small_gicp PLANE_ICP, target extruded",
            "small_gicp",
            prepare("PLANE_ICP"),
            match("PLANE_ICP"),
            pair(_extruded, _z0),
        ),
        Method("small_gicp GICP (z = 0)", "small_gicp", prepare("GICP"), match("GICP"), _z0),
        Method("small_gicp GICP, extruded", "small_gicp", prepare("GICP"), match("GICP"), _extruded),
    ]


def open3d_methods(d: float, iterations: int) -> list[Method]:
    import open3d as o3d

    reg = o3d.pipelines.registration
    criteria = reg.ICPConvergenceCriteria(max_iteration=iterations)
    vec = o3d.utility.Vector3dVector
    point_to_point, point_to_plane = reg.TransformationEstimationPointToPoint(), reg.TransformationEstimationPointToPlane()

    def prepare_points(points3):
        return o3d.geometry.PointCloud(vec(points3))

    def prepare_normals(extruded):
        cloud = o3d.geometry.PointCloud(vec(extruded))
        cloud.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(NEIGHBOURS_O3D))
        n = len(extruded) // 3
        flat = o3d.geometry.PointCloud(vec(extruded[n : 2 * n]))
        flat.normals = vec(np.asarray(cloud.normals)[n : 2 * n])
        return flat

    def match(estimation):
        def f(target, points3):
            r = reg.registration_icp(o3d.geometry.PointCloud(vec(points3)), target, d, np.eye(4), estimation, criteria)
            return _se2(r.transformation)

        return f

    pair = lambda lt, ls: lambda p: (lt(p), ls(p))  # noqa: E731
    return [
        Method("open3d point-to-point", "open3d", prepare_points, match(point_to_point), _z0, separable=False),
        Method(
            "open3d point-to-plane, normals of the extruded target",
            "open3d",
            prepare_normals,
            match(point_to_plane),
            pair(_extruded, _z0),
            separable=False,
        ),
    ]


def git_commit() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short=12", "HEAD"], cwd=Path(__file__).parent, capture_output=True, text=True, check=True
        )
        return out.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def load_scans(data: Path) -> tuple[np.ndarray, list[np.ndarray]]:
    bag = read_bag(data / BAG, odometry=False)
    offset = bag.info.laser_offset or (0.0, 0.0, 0.0)
    stamps, points = [], []
    for scan in bag:
        stamps.append(scan.timestamp)
        points.append(base_points(scan, offset, MAX_RANGE))
    return np.array(stamps), points


def reference_poses(data: Path, stamps: np.ndarray, tum: str | None) -> tuple[np.ndarray, str]:
    """One reference pose per scan (sensor order) and where it came from."""
    if tum:
        traj = read_tum(tum)
        rows = nearest_indices(stamps, traj.timestamps, 1e-6)
        if np.any(rows < 0):
            sys.exit(f"{tum}: {np.count_nonzero(rows < 0)} of {len(stamps)} scan timestamps are not in the trajectory")
        return traj.poses[rows], tum
    path = CACHE / f"intel-slam-{git_commit()}.npz"
    if path.exists():
        z = np.load(path)
        if np.array_equal(z["stamps"], stamps):
            return z["poses"], str(path)
    print(f"running the SLAM once for the reference (cached in {path}) ...", file=sys.stderr, flush=True)
    bag = read_bag(data / BAG, odometry=False)
    r = run_slam(bag, Config(), laser_offset=bag.info.laser_offset or (0.0, 0.0, 0.0))
    if not np.array_equal(r.trajectory.timestamps, stamps):
        sys.exit("the SLAM trajectory does not have one pose per scan in sensor order")
    CACHE.mkdir(parents=True, exist_ok=True)
    np.savez(path, stamps=stamps, poses=r.trajectory.poses)
    return r.trajectory.poses, str(path)


def run(methods: list[Method], scans: list[np.ndarray], pairs: np.ndarray, truth: np.ndarray) -> list[dict]:
    """Times and errors of every method on pairs (i, j) (target i, scan j), interleaved."""
    lifted = [{} for _ in methods]  # per method: scan index -> lifted points (untimed)

    def get(m: int, k: int):
        if k not in lifted[m]:
            lifted[m][k] = methods[m].lift(scans[k])
        return lifted[m][k]

    n = len(pairs)
    build = np.zeros((len(methods), n))
    match = np.zeros((len(methods), n))
    est = np.full((len(methods), n, 3), np.nan)
    gc.disable()
    try:
        for p, (i, j) in enumerate(pairs):
            for m in np.roll(np.arange(len(methods)), p):  # rotate the order from pair to pair
                meth = methods[m]
                a, b = get(m, i), get(m, j)
                if isinstance(a, tuple):  # (target lift, scan lift)
                    a, b = a[0], b[1]
                t0 = time.perf_counter()
                prepared = meth.prepare(a)
                t1 = time.perf_counter()
                pose = meth.match(prepared, b)
                t2 = time.perf_counter()
                build[m, p], match[m, p] = t1 - t0, t2 - t1
                est[m, p] = pose
            if p % 1000 == 999:
                gc.collect()
                for cache in lifted:  # keep only what the next pairs can reuse
                    for k in [k for k in cache if k < i]:
                        del cache[k]
    finally:
        gc.enable()
    out = []
    for m, meth in enumerate(methods):
        e = est[m]
        ok = np.all(np.isfinite(e), axis=1)
        trans = np.hypot(e[:, 0] - truth[:, 0], e[:, 1] - truth[:, 1])
        rot = np.degrees(np.abs(wrap_angle(e[:, 2] - truth[:, 2])))
        total = build[m] + match[m]
        out.append(
            dict(
                name=meth.name,
                separable=meth.separable,
                total_median=np.median(total),
                total_mean=np.mean(total),
                match_median=np.median(match[m]),
                match_mean=np.mean(match[m]),
                trans_median=np.median(trans[ok]) if ok.any() else math.nan,
                trans_mean=np.mean(trans[ok]) if ok.any() else math.nan,
                rot_median=np.median(rot[ok]) if ok.any() else math.nan,
                rot_mean=np.mean(rot[ok]) if ok.any() else math.nan,
                within=np.mean(ok & (trans < 0.05) & (rot < 1.0)),
                failed=int(np.count_nonzero(~ok)),
            )
        )
    return out


def table(rows: list[dict]) -> str:
    us = lambda s: f"{s * 1e6:.0f}"  # noqa: E731
    lines = [
        "| method | build+match median (µs) | build+match mean (µs) | match only median (µs) | match only mean (µs) "
        "| trans err median (cm) | trans err mean (cm) | rot err median (deg) | rot err mean (deg) | within 5 cm / 1° |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        star = "" if r["separable"] else " *"
        fail = f" ({r['failed']} no result)" if r["failed"] else ""
        lines.append(
            f"| {r['name']} | {us(r['total_median'])} | {us(r['total_mean'])} | {us(r['match_median'])}{star} "
            f"| {us(r['match_mean'])}{star} | {r['trans_median'] * 100:.2f} | {r['trans_mean'] * 100:.2f} "
            f"| {r['rot_median']:.3f} | {r['rot_mean']:.3f} | {r['within'] * 100:.1f}%{fail} |"
        )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = os.environ.get("LIDARSLAM_DATA", str(Path(__file__).resolve().parents[2] / "shared" / "data"))
    ap.add_argument("--data", default=default, help="the shared data folder")
    ap.add_argument("--pairs", type=int, default=0, help="seeded sample of this many consecutive pairs (0: all)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--reference", help="TUM trajectory of the bag to use instead of running the SLAM")
    ap.add_argument("--max-distance", type=float, default=0.5, help="correspondence distance, metres (all methods)")
    ap.add_argument("--max-iterations", type=int, default=50, help="iteration cap (all methods)")
    ap.add_argument("--relation-gap", type=int, default=10, help="relations table: at most this many scans apart (0: skip)")
    ap.add_argument("--only", action="append", help="run the methods whose name contains this (repeatable)")
    args = ap.parse_args()
    data = Path(args.data)

    methods = our_methods(args.max_distance, args.max_iterations)
    methods += small_gicp_methods(args.max_distance, args.max_iterations)
    methods += open3d_methods(args.max_distance, args.max_iterations)
    if args.only:
        methods = [m for m in methods if any(o in m.name for o in args.only)]

    stamps, scans = load_scans(data)
    poses, source = reference_poses(data, stamps, args.reference)
    pairs = np.arange(len(scans) - 1)
    if args.pairs:
        rng = np.random.default_rng(args.seed)
        pairs = np.sort(rng.choice(pairs, size=min(args.pairs, len(pairs)), replace=False))
    pairs = np.column_stack((pairs, pairs + 1))
    pairs = pairs[[len(scans[i]) > 0 and len(scans[j]) > 0 for i, j in pairs]]
    truth = relative(poses[pairs[:, 0]], poses[pairs[:, 1]])
    motion = np.hypot(truth[:, 0], truth[:, 1])
    points = np.array([len(s) for s in scans])

    print(f"Intel: {len(scans)} scans, {np.median(points):.0f} points per scan (median, {points.min()}-{points.max()})")
    print(f"{len(pairs)} consecutive pairs; reference motion per pair: median {np.median(motion) * 100:.1f} cm, "
          f"max {motion.max() * 100:.1f} cm; median rotation {np.median(np.degrees(np.abs(truth[:, 2]))):.2f} deg")
    print(f"reference: {source}; commit {git_commit()}; max distance {args.max_distance} m, "
          f"at most {args.max_iterations} iterations, initial guess identity, one thread\n", flush=True)
    print("Against the SLAM trajectory (consecutive pairs):\n")
    print(table(run(methods, scans, pairs, truth)), flush=True)

    if args.relation_gap:
        rel = read_relations(data / RELATIONS)
        i = nearest_indices(rel.t1, stamps, 0.01)  # as the relations metric associates them
        j = nearest_indices(rel.t2, stamps, 0.01)
        keep = (i >= 0) & (j >= 0) & (np.abs(j - i) <= args.relation_gap) & (i != j)
        rpairs = np.column_stack((i[keep], j[keep]))
        rtruth = np.column_stack((rel.x[keep], rel.y[keep], rel.yaw[keep]))
        print(f"\nAgainst the Kümmerle et al. relations at most {args.relation_gap} scans apart "
              f"({len(rpairs)} of {len(rel)}; median {np.median(np.hypot(rtruth[:, 0], rtruth[:, 1])) * 100:.1f} cm, "
              f"{np.median(np.degrees(np.abs(rtruth[:, 2]))):.2f} deg apart):\n")
        print(table(run(methods, scans, rpairs, rtruth)), flush=True)
    print("\n* Open3D builds the target's k-d tree inside registration_icp: its match-only time includes it.")


if __name__ == "__main__":
    main()
