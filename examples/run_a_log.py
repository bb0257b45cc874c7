"""Run SLAM over a whole log from Python, as ``lidarslam run`` does, and look at it.

    python examples/run_a_log.py LOG [--out FOLDER]

LOG is a ROS 1 or ROS 2 bag, a CARMEN log or a ``lidarslam simulate`` folder. With
``--out`` the run's files (trajectory.tum, map.yaml/.pgm/.png, graph.g2o,
metrics.json) are written there, as by the command line.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import lidarslam
from lidarslam import metrics


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("log", type=Path, help="a bag, a CARMEN log or a simulate folder")
    parser.add_argument("--out", type=Path, default=None, help="also write the run's files here")
    args = parser.parse_args()

    log = lidarslam.read(args.log)
    print(f"{log.source}: {len(log)} scans, laser at {log.laser_offset} on the robot")

    def progress(done: int, total: int) -> None:
        if done % 500 == 0 or done == total:
            print(f"  {done} of {total} scans")

    run = lidarslam.run(args.log, out=args.out, progress=progress)
    path = np.hypot(*np.diff(run.trajectory.poses[:, :2], axis=0).T).sum()
    print(f"{len(run.trajectory)} poses over {path:.1f} m in {run.wall_seconds:.1f} s, "
          f"{run.stats['loop_closures']} loop closures")
    if run.log.ground_truth is not None:
        ate = metrics.evaluate(run.trajectory, run.log.ground_truth)["ate_rmse"]
        print(f"ATE RMSE against the ground truth: {ate:.4f} m")
    print(f"map: {run.map.shape[1]} x {run.map.shape[0]} cells, extent {tuple(round(v, 1) for v in run.map.extent)} m")


if __name__ == "__main__":
    main()
