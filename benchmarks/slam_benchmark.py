"""The accuracy benchmark of Kümmerle et al. 2009 on the real logs, one default config.

Runs `run_slam` with the default configuration (no per-dataset tuning) on the Intel,
Freiburg 079 and Freiburg hospital bags in the shared data folder, without odometry
and then with it (`lidarslam run --odometry`: the odometry predicts each scan's
motion), and prints a Markdown table of the relations metric beside the published
figures, with wall time and real-time factor.

    python benchmarks/slam_benchmark.py [--data ../shared/data] [--only intel] [--no-odometry-row]
        [--perturb N] [--every K] [--config FILE] [--angle-convention carmen]
    python benchmarks/slam_benchmark.py --all [...]

``--all`` runs the benchmark over every log with a reference instead (the relations
logs in five seeds, their sparse and drift-injected versions, the eleven corrected
logs: `every_log.py`, whose options follow it).

``--perturb N`` adds N runs of each log (no odometry) with every range multiplied by
``1 + 1e-9 * g`` (g standard normal, seed k for run k): a change far below any sensor's
precision that shows how far the result moves with the tie-breaks and rounding of the
matching on each log (the spread of the figure, not a different experiment).

``--every K`` keeps every K-th scan of each bag (a sparse version of the log: K times
the motion between scans); the relations are scored on the scans kept (relations with
an end dropped are skipped; the table's "relations" column says how many remain).

``--angle-convention carmen`` reads the bags with CARMEN's beam spacing (1 deg for 180
beams, 0.5 deg for 360) instead of the messages' pi/(n-1), which the converter of the
Intel and Freiburg 079 bags chose (`read_bag`); the hospital's messages already hold
its laser's 1 deg steps.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import os
import statistics
import sys
import time
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from lidarslam import metrics
from lidarslam.config import Config, load_config
from lidarslam.io import read_bag, read_relations
from lidarslam.outputs import peak_memory_mb
from lidarslam.pipeline import run_slam
from lidarslam.types import Scan

PERTURBATION = 1e-9  # relative, on every range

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


def perturbed(scans: Iterable[Scan], seed: int) -> Iterator[Scan]:
    """The scans with every range multiplied by ``1 + PERTURBATION * g`` (seeded normal g)."""
    rng = np.random.default_rng(seed)
    for s in scans:
        r = np.asarray(s.ranges, dtype=float)
        yield dataclasses.replace(s, ranges=r * (1.0 + PERTURBATION * rng.standard_normal(r.shape)))


def score(key: str, data: Path, trajectory, offset) -> tuple[dict, dict, str]:
    """The relations error in the log's relations frame, in the other frame, and the frame's name."""
    rel_path, frame = DATASETS[key][2], DATASETS[key][-1]
    relations = read_relations(data / rel_path)
    on_base = metrics.relations_error(trajectory, relations)
    on_laser = metrics.relations_error(metrics.at_offset(trajectory, offset), relations)
    return (on_laser, on_base, frame) if frame == "laser" else (on_base, on_laser, frame)


def main() -> None:
    if sys.argv[1:2] == ["--all"]:
        import every_log

        every_log.main(sys.argv[2:])
        return
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = os.environ.get("LIDARSLAM_DATA", str(Path(__file__).resolve().parents[2] / "shared" / "data"))
    ap.add_argument("--data", default=default)
    ap.add_argument("--only", choices=list(DATASETS), action="append")
    ap.add_argument("--no-odometry-row", action="store_true", help="skip the runs with odometry")
    ap.add_argument("--perturb", type=int, default=0, metavar="N", help="N extra runs per log with ranges perturbed by 1e-9")
    ap.add_argument("--config", help="a TOML config (default: the defaults)")
    ap.add_argument("--every", type=int, default=1, metavar="K", help="keep every K-th scan (a sparse log)")
    ap.add_argument("--angle-convention", choices=["message", "carmen"], default="message", help="beam angles of the bags (read_bag)")
    args = ap.parse_args()
    angles = args.angle_convention
    if args.every < 1:
        ap.error("--every must be >= 1")
    every = args.every
    cfg = load_config(args.config) if args.config else Config()
    print(
        "| dataset | odometry | ours trans (m) | ours rot (deg) | goal | Cartographer 2016 | Graph Mapping 2009 "
        "| relations frame (other frame: trans) | wall (s) | real-time factor | closures | relations |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    runs = [(key, odo) for key in args.only or list(DATASETS) for odo in ((False,) if args.no_odometry_row else (False, True))]
    unperturbed: dict[str, float] = {}
    for key, odo in runs:
        name, bag_path, _, goal, carto, gm, _ = DATASETS[key]
        bag = read_bag(Path(args.data) / bag_path, odometry=odo, angle_convention=angles)
        t0 = time.perf_counter()
        offset = bag.info.laser_offset or (0.0, 0.0, 0.0)
        r = run_slam(itertools.islice(bag, 0, None, every), cfg, laser_offset=offset, odometry=odo)
        wall = time.perf_counter() - t0
        e, other, frame = score(key, Path(args.data), r.trajectory, offset)
        if not odo:
            unperturbed[key] = e["trans_abs_mean"]
        duration = r.trajectory.duration
        print(
            f"| {name} | {'yes' if odo else 'no'} | {e['trans_abs_mean']:.4f} ± {e['trans_abs_std']:.4f} | {e['rot_abs_mean']:.3f} ± {e['rot_abs_std']:.3f} "
            f"| {goal[0]} / {goal[1]} | {carto[0]} / {carto[1]} | {gm[0]} / {gm[1]} | {frame} ({other['trans_abs_mean']:.4f}) | {wall:.1f} | {duration / wall:.0f}x "
            f"| {r.stats['loop_closures']} | {e['n']} |",
            flush=True,
        )
    if args.perturb > 0:
        print(f"\nRanges perturbed by a relative {PERTURBATION:g} (no odometry; translation error, m, in the relations frame):\n")
        print("| dataset | unperturbed | " + " | ".join(f"seed {k}" for k in range(1, args.perturb + 1)) + " | median | min - max |")
        print("|---|---|" + "---|" * args.perturb + "---|---|")
        for key in unperturbed:
            name, bag_path = DATASETS[key][0], DATASETS[key][1]
            figures = []
            for k in range(1, args.perturb + 1):
                bag = read_bag(Path(args.data) / bag_path, odometry=False, angle_convention=angles)
                offset = bag.info.laser_offset or (0.0, 0.0, 0.0)
                r = run_slam(perturbed(itertools.islice(bag, 0, None, every), k), cfg, laser_offset=offset)
                figures.append(score(key, Path(args.data), r.trajectory, offset)[0]["trans_abs_mean"])
            every = [unperturbed[key], *figures]
            print(
                f"| {name} | {unperturbed[key]:.4f} | " + " | ".join(f"{v:.4f}" for v in figures)
                + f" | {statistics.median(every):.4f} | {min(every):.4f} - {max(every):.4f} |",
                flush=True,
            )
    print(f"\npeak memory {peak_memory_mb():.0f} MiB")


if __name__ == "__main__":
    main()
