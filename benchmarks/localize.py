"""Localization on a saved map (issue 20, item 2): each relations log mapped by the SLAM
(`lidarslam run`), then the same log localized on that map (`lidarslam localize`,
no initial pose: the global search finds the first scan). Prints a Markdown table:
the relations error of the SLAM's trajectory and of the localized one (the log's
relations frame), time per scan, scans localized; and, for starts at a quarter, half
and three quarters of the log (no initial pose), whether and how fast the global
search found the robot and the relations error of the next 1000 scans.

    python benchmarks/localize.py [--data ../shared/data] [--only intel]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from slam_benchmark import DATASETS, score  # noqa: E402

import lidarslam  # noqa: E402
from lidarslam.io import read_bag  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=str(Path(__file__).resolve().parents[2] / "shared" / "data"))
    parser.add_argument("--only", choices=sorted(DATASETS), action="append")
    args = parser.parse_args()
    data = Path(args.data)
    rows = []
    starts = []
    for key in args.only or ["intel", "fr079"]:
        path = data / DATASETS[key][1]
        if not path.exists():
            print(f"(no {path})")
            continue
        bag = read_bag(path, odometry=False)
        offset = bag.info.laser_offset or (0.0, 0.0, 0.0)
        scans = list(bag)
        t0 = time.perf_counter()
        slam = lidarslam.Slam(laser_offset=offset)
        for s in scans:
            slam.add(s)
        slam.finish()
        wall_slam = time.perf_counter() - t0
        with tempfile.TemporaryDirectory() as tmp:
            yaml = Path(tmp) / "map.yaml"
            slam.map().save(yaml)
            loc = lidarslam.Localizer(yaml, laser_offset=offset)
            seconds = []
            for s in scans:
                t = time.perf_counter()
                loc.add(s)
                seconds.append(time.perf_counter() - t)
            e_slam = score(key, data, slam.trajectory(), offset)[0]
            e_loc = score(key, data, loc.trajectory(), offset)[0]
            ms = 1000 * np.array(seconds)
            rows.append(
                f"| {DATASETS[key][0]} | {e_slam['trans_abs_mean']:.4f} / {e_slam['rot_abs_mean']:.3f} deg "
                f"| {e_loc['trans_abs_mean']:.4f} / {e_loc['rot_abs_mean']:.3f} deg | {int(loc.localized.sum())} of {len(scans)} "
                f"| {statistics.median(ms[1:]):.2f} / {ms[1:].mean():.2f} | {ms[0] / 1000:.2f} | {wall_slam:.1f} / {sum(seconds):.1f} |"
            )
            for frac in (0.25, 0.5, 0.75):
                k = int(frac * len(scans))
                part = lidarslam.Localizer(yaml, laser_offset=offset)
                t = time.perf_counter()
                first = part.add(scans[k])
                search = time.perf_counter() - t
                for s in scans[k + 1 : k + 1000]:
                    part.add(s)
                e = score(key, data, part.trajectory(), offset)[0]
                starts.append(
                    f"| {DATASETS[key][0]} | {k} | {'yes' if first.found else 'no'} | {search:.2f} "
                    f"| {e['trans_abs_mean']:.4f} ({e['n']}) | {part.stats['lost']} |"
                )
        print(rows[-1], flush=True)
    print()
    print("| log | SLAM: relations (m) | localized on the SLAM's map: relations (m) | scans localized | ms/scan: median / mean | first scan's global search (s) | wall: SLAM / localize (s) |")
    print("|---|---|---|---|---|---|---|")
    print("\n".join(rows))
    print()
    print("| log | start scan (no initial pose) | found at it | global search (s) | relations error of the next 1000 scans (m, relations) | lost |")
    print("|---|---|---|---|---|---|")
    print("\n".join(starts))


if __name__ == "__main__":
    main()
