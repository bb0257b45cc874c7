"""Feed SLAM one scan at a time, as a live sensor or a ROS 2 callback would.

The scans come from a generator (here the simulator's office world; a driver's or a
subscription's callback would call ``slam.add_scan`` the same way). Midway the graph
is optimized so that the map so far is corrected while the robot drives on; at the
end the map is saved as a map_server pair.

    python examples/stream_scans.py [--scans N] [--out FOLDER]
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Iterator
from pathlib import Path

import numpy as np

import lidarslam
from lidarslam.sim import simulate


def laser_scans(count: int) -> Iterator[tuple[float, np.ndarray, float, float]]:
    """(stamp, ranges, angle_min, angle_increment) of the first ``count`` scans of the
    simulated office: what a LaserScan message holds."""
    cfg = lidarslam.Config()
    cfg = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, world="office", heading="follow"))
    for scan in simulate(cfg, seed=0).scans[:count]:
        yield scan.timestamp, scan.ranges, scan.angle_min, scan.angle_increment


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scans", type=int, default=800, help="scans to feed (default 800)")
    parser.add_argument("--out", type=Path, default=Path("stream-out"), help="folder for map.yaml / map.pgm")
    args = parser.parse_args()

    slam = lidarslam.Slam()
    for k, (stamp, ranges, angle_min, angle_increment) in enumerate(laser_scans(args.scans)):
        x, y, theta = slam.add_scan(ranges, angle_min, angle_increment, stamp, range_max=12.0)
        if k % 200 == 0:
            print(f"scan {k}: x {x:+.2f} m, y {y:+.2f} m, heading {np.degrees(theta):+.1f} deg")
        if k == args.scans // 2:
            slam.optimize()  # the map so far, corrected by the loops closed so far
    slam.finish()

    trajectory = slam.trajectory()
    stats = slam.stats
    print(f"{len(trajectory)} poses, {stats['loop_closures']} loop closures, {stats['submaps']} submaps")
    args.out.mkdir(parents=True, exist_ok=True)
    occupancy = slam.map()
    occupancy.save(args.out / "map.yaml")
    print(f"map {occupancy.shape[1]} x {occupancy.shape[0]} cells of {occupancy.cell_m} m, "
          f"{int(occupancy.occupied.sum())} occupied: {args.out / 'map.yaml'}")


if __name__ == "__main__":
    main()
