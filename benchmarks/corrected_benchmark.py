"""ATE on the eleven "corrected" CARMEN logs, one default config, no odometry.

The corrected logs (SOURCES.md, section 2) hold the scans GMapping integrated, about a
metre apart, each with its corrected (near-ground-truth) pose. Every laser line gives
one scan and one reference pose, and `run_slam` gives one pose per scan, so the two
are paired by order (the logs' stamps are rebased, and in some all equal). The
estimate is aligned to the reference by the SE(2) least-squares fit (no scale), and
the table gives the RMSE of the position errors, with wall time and peak memory.
Each log runs in its own process (its own peak memory; `--timeout` bounds it).

    python benchmarks/corrected_benchmark.py [--data ../shared/data] [--only orebro] [--every K]
        [--perturb SEED] [--jobs N] [--timeout 900] [--json out.jsonl]

``--every K`` keeps every K-th scan (a sparser log); ``--config FILE`` a TOML config;
``--perturb SEED`` multiplies every range by ``1 + 1e-9 * g`` (g standard normal, seeded),
as `slam_benchmark.py --perturb` does: the spread of a figure, not another experiment;
``--jobs N`` runs N logs at a time (the figures do not change; wall times are then not
those of a quiet machine).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

LOGS = {
    "intel": "intel/intel-corrected.log.gz",
    "fr079": "fr079/freiburg-079-corrected.log.gz",
    "fr101": "fr101/freiburg-101-corrected.log.gz",
    "fr-campus": "fr-campus/freiburg-campus-corrected.log.gz",
    "orebro": "orebro/orebro-corrected.log.gz",
    "seattle": "seattle/seattle-corrected.log.gz",
    "fhw": "fhw/fhw-corrected.log.gz",
    "edmonton": "edmonton/edmonton-corrected.log.gz",
    "belgioioso": "belgioioso/belgioioso-corrected.log.gz",
    "acapulco": "acapulco/acapulco-corrected.log.gz",
    "infinite-corridor": "infinite-corridor/infinite-corridor-corrected.log.gz",
}


def one(data: Path, key: str, every: int, config: str | None, out: str | None, seed: int = 0) -> dict:
    """Runs one log in this process; the figures as a dict."""
    import numpy as np

    from lidarslam import metrics
    from lidarslam.config import Config, load_config
    from lidarslam.io import read_carmen, read_carmen_poses
    from lidarslam.outputs import peak_memory_mb
    from lidarslam.pipeline import run_slam

    path = data / LOGS[key]
    cfg = load_config(config) if config else Config()
    scans = list(read_carmen(path))[::every]
    if seed:
        from slam_benchmark import perturbed

        scans = list(perturbed(scans, seed))
    reference = read_carmen_poses(path).poses[::every]
    t0 = time.perf_counter()
    r = run_slam(scans, cfg)
    wall = time.perf_counter() - t0
    est = r.trajectory.poses
    aligned = metrics.align(est, reference, "se2")
    ate = metrics._ate_of(aligned, reference)
    steps = np.hypot(*np.diff(reference[:, :2], axis=0).T)
    if out:
        np.savetxt(out, np.hstack([aligned, reference]), fmt="%.6f")
    return {
        "log": key,
        "every": every,
        "scans": len(scans),
        "median_step_m": float(np.median(steps)) if len(steps) else 0.0,
        "ate_rmse": ate["ate_rmse"],
        "ate_max": ate["ate_max"],
        "wall_s": wall,
        "peak_mb": peak_memory_mb(),
        "loop_closures": r.stats.get("loop_closures"),
        "wide_matches": r.stats.get("wide_matches"),
        "lost_scans": r.stats.get("lost_scans"),
        "seed": seed,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = os.environ.get("LIDARSLAM_DATA", str(Path(__file__).resolve().parents[2] / "shared" / "data"))
    ap.add_argument("--data", default=default)
    ap.add_argument("--only", choices=list(LOGS), action="append")
    ap.add_argument("--every", type=int, default=1, metavar="K", help="keep every K-th scan")
    ap.add_argument("--config", help="a TOML config (default: the defaults)")
    ap.add_argument("--perturb", type=int, default=0, metavar="SEED", help="perturb the ranges by 1e-9 (seeded; 0 = not)")
    ap.add_argument("--jobs", type=int, default=1, metavar="N", help="logs run at a time")
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per log")
    ap.add_argument("--json", help="append each log's figures to this file (JSON lines)")
    ap.add_argument("--save", help="directory: write each log's aligned estimate and reference")
    ap.add_argument("--one", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.every < 1:
        ap.error("--every must be >= 1")
    if args.one:
        out = str(Path(args.save) / f"{args.one}.txt") if args.save else None
        print(json.dumps(one(Path(args.data), args.one, args.every, args.config, out, args.perturb)))
        return
    if args.jobs < 1:
        ap.error("--jobs must be >= 1")
    if args.save:
        Path(args.save).mkdir(parents=True, exist_ok=True)
    print("| log | scans | median step (m) | ATE RMSE (m) | ATE max (m) | closures | wide matches | wall (s) | peak (MiB) |")
    print("|---|---|---|---|---|---|---|---|---|")
    rmses = []
    keys = args.only or list(LOGS)

    def launch(key: str) -> subprocess.CompletedProcess | None:
        cmd = [sys.executable, __file__, "--one", key, "--data", args.data, "--every", str(args.every)]
        cmd += ["--perturb", str(args.perturb)]
        cmd += ["--config", args.config] if args.config else []
        cmd += ["--save", args.save] if args.save else []
        try:
            return subprocess.run(cmd, capture_output=True, text=True, timeout=args.timeout)
        except subprocess.TimeoutExpired:
            return None

    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        for key, done in zip(keys, pool.map(launch, keys)):
            if done is None:
                print(f"| {key} | | | not finished in {args.timeout:.0f} s | | | | | |", flush=True)
                rmses.append(float("inf"))
                continue
            if done.returncode != 0:
                print(f"| {key} | failed: {done.stderr.strip().splitlines()[-1:]} |", flush=True)
                rmses.append(float("inf"))
                continue
            r = json.loads(done.stdout.strip().splitlines()[-1])
            rmses.append(r["ate_rmse"])
            if args.json:
                with open(args.json, "a") as f:
                    f.write(json.dumps(r) + "\n")
            print(
                f"| {key} | {r['scans']} | {r['median_step_m']:.2f} | {r['ate_rmse']:.3f} | {r['ate_max']:.3f} "
                f"| {r['loop_closures']} | {r['wide_matches']} | {r['wall_s']:.1f} | {r['peak_mb']:.0f} |",
                flush=True,
            )
    print(f"\nmedian ATE RMSE {statistics.median(rmses):.3f} m, worst {max(rmses):.3f} m")


if __name__ == "__main__":
    main()
