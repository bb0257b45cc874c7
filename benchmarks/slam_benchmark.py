"""The accuracy benchmark of Kümmerle et al. 2009 on the real logs, one default config.

Runs `run_slam` with the default configuration (no per-dataset tuning) on the Intel,
Freiburg 079 and Freiburg hospital bags in the shared data folder, without odometry
and then with it (`lidarslam run --odometry`: the odometry predicts each scan's
motion), and prints a Markdown table of the relations metric beside the published
figures, with wall time and real-time factor.

    python benchmarks/slam_benchmark.py [--data ../shared/data] [--only intel] [--no-odometry-row]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

from lidarslam import metrics
from lidarslam.config import Config
from lidarslam.io import read_bag, read_relations
from lidarslam.outputs import peak_memory_mb
from lidarslam.pipeline import run_slam

DATASETS = {
    "intel": ("Intel", "intel/intel.orig.bag", "intel/intel.relations", (0.020, 0.30), (0.0229, 0.453), (0.031, 1.3), "base"),
    "fr079": ("Freiburg 079", "fr079/fr079.orig.bag", "fr079/fr079.relations", (0.040, 0.50), (0.0452, 0.538), (0.056, 0.6), "laser"),
    "fr-clinic": (
        "Freiburg hospital",
        "fr-clinic/fr-clinic_robotlaser.orig.bag",
        "fr-clinic/fr-clinic.relations",
        (0.100, 0.70),
        (0.1078, 0.747),
        (0.143, 0.9),
        "base",
    ),
}
# The frame each relations file is of. Intel's laser sits on the base (offset 0). Freiburg
# 079's relations fit the laser's poses (0.04 m ahead of the base), the hospital's the
# base's: the log's own odometry agrees better in that frame too (BENCHMARKS.md), so it
# is the ground truth's definition, not a tuning. Both frames are printed.


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = os.environ.get("LIDARSLAM_DATA", str(Path(__file__).resolve().parents[2] / "shared" / "data"))
    ap.add_argument("--data", default=default)
    ap.add_argument("--only", choices=list(DATASETS), action="append")
    ap.add_argument("--no-odometry-row", action="store_true", help="skip the runs with odometry")
    args = ap.parse_args()
    cfg = Config()
    print(
        "| dataset | odometry | ours trans (m) | ours rot (deg) | goal | Cartographer 2016 | Graph Mapping 2009 "
        "| relations frame (other frame: trans) | wall (s) | real-time factor | closures |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    runs = [(key, odo) for key in args.only or list(DATASETS) for odo in ((False,) if args.no_odometry_row else (False, True))]
    for key, odo in runs:
        name, bag_path, rel_path, goal, carto, gm, frame = DATASETS[key]
        bag = read_bag(Path(args.data) / bag_path, odometry=odo)
        t0 = time.perf_counter()
        r = run_slam(bag, cfg, laser_offset=bag.info.laser_offset or (0.0, 0.0, 0.0), odometry=odo)
        wall = time.perf_counter() - t0
        relations = read_relations(Path(args.data) / rel_path)
        offset = bag.info.laser_offset or (0.0, 0.0, 0.0)
        on_base = metrics.relations_error(r.trajectory, relations)
        on_laser = metrics.relations_error(metrics.at_offset(r.trajectory, offset), relations)
        e, other = (on_laser, on_base) if frame == "laser" else (on_base, on_laser)
        duration = r.trajectory.duration
        print(
            f"| {name} | {'yes' if odo else 'no'} | {e['trans_abs_mean']:.4f} ± {e['trans_abs_std']:.4f} | {e['rot_abs_mean']:.3f} ± {e['rot_abs_std']:.3f} "
            f"| {goal[0]} / {goal[1]} | {carto[0]} / {carto[1]} | {gm[0]} / {gm[1]} | {frame} ({other['trans_abs_mean']:.4f}) | {wall:.1f} | {duration / wall:.0f}x "
            f"| {r.stats['loop_closures']} |",
            flush=True,
        )
    print(f"\npeak memory {peak_memory_mb():.0f} MiB")


if __name__ == "__main__":
    main()
