"""One benchmark over every log with a reference (issue 17, item 6), one default config.

The cases, each run in its own process (its own peak memory; ``--timeout`` bounds it):

- the three relations logs of Kümmerle et al. 2009 (Intel, Freiburg 079, the Freiburg
  hospital), no odometry, in ``--seeds`` runs: seed 0 as recorded, seeds 1.. with every
  range multiplied by ``1 + 1e-9 * g`` (g standard normal, seeded; `slam_benchmark.py
  --perturb`): the spread of a figure, not another experiment. Scored by the relations
  metric (mean translational and rotational error) in the relations' frame;
- their sparse versions: every 5th and every 10th scan (the relations whose two scans
  are both kept), and Intel with an injected drift (`[slam.pose_graph]
  inject_drift_deg_per_m = 0.5`, `inject_scale = 0.02`: every tracking constraint
  turned and stretched), and Intel kidnapped (scans 6000-8999 cut out, the stamps of
  the rest continuing: the robot carried 26 m between two scans, as
  `frontend/lost.rs`'s kidnapping test does in simulation), and Intel in stamp order
  (the order a ROS 2 copy of the bag, which has no ``header.seq``, is read in: 2,591
  scans up to 14 places from where they were taken), each in ``--variant-seeds`` runs;
- the eleven corrected CARMEN logs (SOURCES.md, section 2), by the ATE RMSE against
  their corrected poses after the SE(2) least-squares alignment; each laser line is
  one scan and one reference pose, so the two are paired by order (their stamps are
  rebased, and in some logs all equal): ``--corrected-seeds`` runs each.

    python benchmarks/slam_benchmark.py --all [--seeds 5] [--variant-seeds 3] [--corrected-seeds 1] [--jobs 2]
        [--only LABEL] [--kind corrected] [--json runs.jsonl] [--maps DIR] [--config FILE] [--timeout 900]

The table has one row per case: the figure's median over the seeds and its worst, the
goal where the issue sets one, the median wall time and the largest peak memory.
``--maps DIR`` writes each run's map (``LABEL.png`` for seed 0, ``LABEL_seedN.png``: the
estimate in red, a corrected log's aligned reference in blue) to look at; ``--json`` appends every run's
figures (JSON lines).
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import statistics
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

RELATIONS_LOGS = ("intel", "fr079", "fr-clinic")
SPARSE_EVERY = (5, 10)
DRIFT = {"inject_drift_deg_per_m": 0.5, "inject_scale": 0.02}
# The goals of issue 17 ("Done when"): relations logs (m, deg), corrected logs (m).
RELATIONS_GOALS = {"intel": (0.016, 0.26), "fr079": (0.040, 0.45), "fr-clinic": (0.100, 0.70)}
CORRECTED_GOAL_M = 0.25
KIDNAP = (6000, 9000)


@dataclasses.dataclass(frozen=True)
class Case:
    """One log, or one variant of it, to run in every seed."""

    label: str
    kind: str  # "relations" | "corrected"
    log: str
    every: int = 1
    drift: bool = False
    cut: tuple[int, int] | None = None  # scans [a, b) not fed: a kidnapping
    stamp_order: bool = False  # the scans sorted by stamp, as a bag without header.seq gives them

    @property
    def variant(self) -> bool:
        """Sparse, drifted, kidnapped or reordered: not the log as recorded."""
        return self.every != 1 or self.drift or self.cut is not None or self.stamp_order


def cases() -> list[Case]:
    from corrected_benchmark import LOGS

    out = [Case(key, "relations", key) for key in RELATIONS_LOGS]
    out += [Case(f"{key} every {k}th", "relations", key, every=k) for key in ("intel", "fr079") for k in SPARSE_EVERY]
    out.append(Case("intel, injected drift", "relations", "intel", drift=True))
    out.append(Case("intel, kidnapped", "relations", "intel", cut=KIDNAP))
    out.append(Case("intel, stamp order", "relations", "intel", stamp_order=True))
    out += [Case(f"{key} corrected", "corrected", key) for key in LOGS]
    return out


def run_case(case: Case, seed: int, data: Path, maps: Path | None, config: str | None = None) -> dict:
    """Runs one case in this process; its figures as a dict."""
    import numpy as np

    from corrected_benchmark import LOGS
    from slam_benchmark import DATASETS, perturbed, score

    from lidarslam import metrics
    from lidarslam.config import Config, apply_overrides, load_config
    from lidarslam.io import read_bag, read_carmen, read_carmen_poses
    from lidarslam.outputs import peak_memory_mb
    from lidarslam.pipeline import build_map_pixels, map_range, run_slam
    from lidarslam.types import Trajectory

    cfg = load_config(config) if config else Config()
    if case.drift:
        cfg = apply_overrides(cfg, {"slam": {"pose_graph": dict(DRIFT)}}, "the drift case")
    reference = None
    offset = (0.0, 0.0, 0.0)
    if case.kind == "relations":
        bag = read_bag(data / DATASETS[case.log][1], odometry=False)
        offset = bag.info.laser_offset or offset
        scans = list(itertools.islice(bag, 0, None, case.every))
        if case.stamp_order:
            scans.sort(key=lambda s: s.timestamp)  # stable: equal stamps keep their order
    else:
        path = data / LOGS[case.log]
        scans = list(read_carmen(path))[:: case.every]
        reference = read_carmen_poses(path).poses[:: case.every]
    fed = scans
    if case.cut:
        # No gap in time to give the kidnapping away: the rest's stamps go on 0.1 s later.
        a, b = case.cut
        scans = scans[:a] + scans[b:]
        shift = scans[a].timestamp - scans[a - 1].timestamp - 0.1
        fed = scans[:a] + [dataclasses.replace(s, timestamp=s.timestamp - shift) for s in scans[a:]]
    if seed:
        fed = list(perturbed(fed, seed))
    t0 = time.perf_counter()
    r = run_slam(fed, cfg, laser_offset=offset)
    wall = time.perf_counter() - t0
    row = {
        "label": case.label,
        "seed": seed,
        "scans": len(scans),
        "wall_s": wall,
        "loop_closures": r.stats.get("loop_closures"),
        "wide_matches": r.stats.get("wide_matches"),
        "held_scans": r.stats.get("held_scans"),
        "lost": r.stats.get("lost"),
    }
    drawn = [(r.trajectory.poses[:, :2], (220, 40, 40), "estimate")]
    if case.kind == "relations":
        # Scored on the scans' own stamps (a kidnapping's relations across the cut compare
        # the two maps).
        trajectory = Trajectory(np.array([s.timestamp for s in scans]), r.trajectory.poses)
        e = score(case.log, data, trajectory, offset)[0]
        row.update(trans_m=e["trans_abs_mean"], rot_deg=e["rot_abs_mean"], relations=e["n"])
        poses = r.trajectory.poses
    else:
        aligned = metrics.align(r.trajectory.poses, reference, "se2")
        ate = metrics._ate_of(aligned, reference)
        row.update(ate_m=ate["ate_rmse"], ate_max_m=ate["ate_max"])
        poses = aligned
        drawn = [(reference[:, :2], (30, 120, 230), "reference"), (aligned[:, :2], (220, 40, 40), "estimate")]
    row["peak_mb"] = peak_memory_mb()  # the run's: before the map drawn to look at
    if maps is not None:
        from lidarslam.plot import render_map_pixels_png

        pixels, origin = build_map_pixels(poses, scans, cfg.map, laser_offset=offset, max_range=map_range(cfg, "slam"))
        name = case.label.replace(" ", "_").replace(",", "") + (f"_seed{seed}" if seed else "")
        render_map_pixels_png(maps / f"{name}.png", pixels, cfg.map.cell_m, origin, drawn)
    return row


def _most_lost(rows: list[dict]) -> str:
    """The most times a run was lost; "-" where the build does not report it."""
    counts = [r["lost"] for r in rows if r.get("lost") is not None]
    return str(max(counts)) if counts else "-"


def _median_worst(values: list[float]) -> str:
    if not values:
        return "-"
    return f"{statistics.median(values):.4f} / {max(values):.4f}"


def table(rows: list[dict], by_case: list[Case], seeds: dict[str, int]) -> list[str]:
    """The Markdown table: one row per case, its figures over the seeds run."""
    lines = [
        "| case | scans | seeds | figure | median / worst | worst / median | goal | closures (median) "
        "| wide matches (median) | times lost (max) | wall s (median) | peak MiB (max) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for case in by_case:
        mine = [r for r in rows if r["label"] == case.label]
        done = [r for r in mine if "error" not in r]
        failed = len(mine) - len(done)
        if not done:
            lines.append(f"| {case.label} | | {seeds[case.label]} | {mine[0]['error'] if mine else 'not run'} | | | | | | | | |")
            continue
        key = "trans_m" if case.kind == "relations" else "ate_m"
        values = [r[key] for r in done]
        figure = "relations: m" if case.kind == "relations" else "ATE RMSE: m"
        goal = "-"
        if case.kind == "relations" and not case.variant:
            g = RELATIONS_GOALS[case.log]
            goal = f"{g[0]} m, {g[1]} deg"
            rot = [r["rot_deg"] for r in done]
            figure = f"relations: m (deg {statistics.median(rot):.3f} / {max(rot):.3f})"
        elif case.kind == "corrected":
            goal = f"{CORRECTED_GOAL_M} m"
        med = statistics.median(values)
        ratio = max(values) / med if med > 0 else float("inf")
        note = f" ({failed} failed)" if failed else ""
        lines.append(
            f"| {case.label} | {done[0]['scans']} | {len(done)}{note} | {figure} | {_median_worst(values)} | {ratio:.2f} "
            f"| {goal} | {statistics.median(r['loop_closures'] or 0 for r in done):.0f} "
            f"| {statistics.median(r['wide_matches'] or 0 for r in done):.0f} | {_most_lost(done)} "
            f"| {statistics.median(r['wall_s'] for r in done):.1f} | {max(r['peak_mb'] for r in done):.0f} |"
        )
    return lines


def main(argv: list[str] | None = None) -> None:
    import os

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = os.environ.get("LIDARSLAM_DATA", str(Path(__file__).resolve().parents[2] / "shared" / "data"))
    ap.add_argument("--data", default=default)
    ap.add_argument("--seeds", type=int, default=5, help="runs of each relations case (seed 0 unperturbed)")
    ap.add_argument("--variant-seeds", type=int, default=3, help="runs of each sparse, drifted or kidnapped version")
    ap.add_argument("--corrected-seeds", type=int, default=1, help="runs of each corrected log")
    ap.add_argument("--only", action="append", help="a case's label (repeatable); default: every case")
    ap.add_argument("--kind", choices=["relations", "corrected"], help="only the cases of this kind")
    ap.add_argument("--jobs", type=int, default=1, help="runs at a time (wall times are then not a quiet machine's)")
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per run")
    ap.add_argument("--json", help="append every run's figures to this file (JSON lines)")
    ap.add_argument("--maps", help="a folder: write each run's map as a PNG")
    ap.add_argument("--config", help="a TOML config (default: the defaults)")
    ap.add_argument("--one", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if min(args.seeds, args.variant_seeds, args.corrected_seeds, args.jobs) < 1:
        ap.error("--seeds, --variant-seeds, --corrected-seeds and --jobs must be >= 1")
    by_label = {c.label: c for c in cases()}
    if args.one:
        label, seed = json.loads(args.one)
        maps = Path(args.maps) if args.maps else None
        print(json.dumps(run_case(by_label[label], seed, Path(args.data), maps, args.config)))
        return
    unknown = [k for k in args.only or [] if k not in by_label]
    if unknown:
        ap.error(f"unknown case {unknown[0]!r}; the cases: {', '.join(by_label)}")
    chosen = [by_label[k] for k in args.only] if args.only else list(by_label.values())
    chosen = [c for c in chosen if args.kind in (None, c.kind)]
    def seeds_of(c: Case) -> int:
        if c.kind == "corrected":
            return args.corrected_seeds
        return args.variant_seeds if c.variant else args.seeds

    seeds = {c.label: seeds_of(c) for c in chosen}
    runs = [(c.label, s) for c in chosen for s in range(seeds[c.label])]
    if args.maps:
        Path(args.maps).mkdir(parents=True, exist_ok=True)

    def launch(run: tuple[str, int]) -> dict:
        cmd = [sys.executable, __file__, "--one", json.dumps(run), "--data", args.data]
        cmd += ["--maps", args.maps] if args.maps else []
        cmd += ["--config", args.config] if args.config else []
        try:
            done = subprocess.run(cmd, capture_output=True, text=True, timeout=args.timeout)
        except subprocess.TimeoutExpired:
            return {"label": run[0], "seed": run[1], "error": f"not finished in {args.timeout:.0f} s"}
        if done.returncode != 0:
            last = (done.stderr.strip().splitlines() or ["no message"])[-1]
            return {"label": run[0], "seed": run[1], "error": f"failed: {last}"}
        return json.loads(done.stdout.strip().splitlines()[-1])

    rows = []
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        for row in pool.map(launch, runs):
            rows.append(row)
            print(json.dumps(row), file=sys.stderr, flush=True)
            if args.json:
                with open(args.json, "a") as f:
                    f.write(json.dumps(row) + "\n")
    print("\n".join(table(rows, chosen, seeds)))
    by_log: dict[str, list[float]] = {}
    for r in rows:
        if "ate_m" in r:
            by_log.setdefault(r["label"], []).append(r["ate_m"])
    corrected = [statistics.median(v) for v in by_log.values()]
    if corrected:
        print(f"\ncorrected logs: median of the logs' ATE RMSE {statistics.median(corrected):.3f} m, worst {max(corrected):.3f} m")


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    main()
