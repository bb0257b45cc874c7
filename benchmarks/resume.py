"""Resuming a saved map (issue 20, item 3): each relations log split in two halves, the
first mapped and saved (`Slam.save_state`, as `lidarslam run --save-state`), the
second tracked by the resumed system (`Slam.resume`, as `run --resume`), against one
run over the whole log, side by side. Prints a Markdown table: relations error (the
log's relations frame) of the whole trajectory and of the relations within the second
half, closures between the halves, the state file's size and the time to save and to
resume it.

    python benchmarks/resume.py [--data ../shared/data] [--only intel] [--split 0.5]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from slam_benchmark import DATASETS, score  # noqa: E402

import lidarslam  # noqa: E402
from lidarslam import metrics  # noqa: E402
from lidarslam.io import Relations, read_bag, read_relations  # noqa: E402


def second_half_error(key: str, data: Path, trajectory: lidarslam.Trajectory, offset, t_split: float) -> float:
    """The mean translation error of the relations whose both ends lie in the second half."""
    rel = read_relations(data / DATASETS[key][2])
    keep = (rel.t1 >= t_split) & (rel.t2 >= t_split)
    sub = Relations(rel.t1[keep], rel.t2[keep], rel.x[keep], rel.y[keep], rel.yaw[keep])
    traj = metrics.at_offset(trajectory, offset) if DATASETS[key][-1] == "laser" else trajectory
    return metrics.relations_error(traj, sub)["trans_abs_mean"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=str(Path(__file__).resolve().parents[2] / "shared" / "data"))
    parser.add_argument("--only", choices=sorted(DATASETS), action="append")
    parser.add_argument("--split", type=float, default=0.5, help="fraction of the scans in the first part")
    args = parser.parse_args()
    data = Path(args.data)
    print("| log | whole run: relations (m) | resumed: relations (m) | 2nd half only: whole / resumed (m) "
          "| closures across | state (MB) | save / resume (s) | wall: whole / first + second (s) |")
    print("|---|---|---|---|---|---|---|---|")
    for key in args.only or ["intel", "fr079"]:
        path = data / DATASETS[key][1]
        if not path.exists():
            print(f"| {DATASETS[key][0]} | (no {path}) |")
            continue
        bag = read_bag(path, odometry=False)
        offset = bag.info.laser_offset or (0.0, 0.0, 0.0)
        scans = list(bag)
        split = int(len(scans) * args.split)
        t_split = scans[split].timestamp

        t0 = time.perf_counter()
        whole = lidarslam.Slam(laser_offset=offset, keep_map=False)
        for s in scans:
            whole.add(s)
        whole.finish()
        wall_whole = time.perf_counter() - t0

        t0 = time.perf_counter()
        first = lidarslam.Slam(laser_offset=offset, keep_map=False)
        for s in scans[:split]:
            first.add(s)
        first.finish()
        wall_first = time.perf_counter() - t0
        first_nodes = first.stats["nodes"]
        with tempfile.TemporaryDirectory() as tmp:
            state = Path(tmp) / f"{key}.state"
            t0 = time.perf_counter()
            first.save_state(state)
            t_save = time.perf_counter() - t0
            size = state.stat().st_size / 1e6
            t0 = time.perf_counter()
            resumed = lidarslam.Slam.resume(state, laser_offset=offset, keep_map=False)
            t_resume = time.perf_counter() - t0
        t0 = time.perf_counter()
        for s in scans[split:]:
            resumed.add(s)
        resumed.finish()
        wall_second = time.perf_counter() - t0
        across = sum(
            1
            for line in resumed.graph_g2o().splitlines()
            if line.startswith("EDGE_SE2")
            and (lambda a, b: a < first_nodes <= b and b > a + 1)(*map(int, line.split()[1:3]))
        )
        e_whole = score(key, data, whole.trajectory(), offset)[0]
        e_res = score(key, data, resumed.trajectory(), offset)[0]
        h_whole = second_half_error(key, data, whole.trajectory(), offset, t_split)
        h_res = second_half_error(key, data, resumed.trajectory(), offset, t_split)
        print(
            f"| {DATASETS[key][0]} | {e_whole['trans_abs_mean']:.4f} / {e_whole['rot_abs_mean']:.3f} deg "
            f"| {e_res['trans_abs_mean']:.4f} / {e_res['rot_abs_mean']:.3f} deg | {h_whole:.4f} / {h_res:.4f} "
            f"| {across} | {size:.1f} | {t_save:.2f} / {t_resume:.2f} | {wall_whole:.1f} / {wall_first:.1f} + {wall_second:.1f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
