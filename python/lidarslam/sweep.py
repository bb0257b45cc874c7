"""The study's experiment: both algorithms over resolutions, precision and runtime.

For each resolution r (cells per metre) the default world is simulated with the
lidar seeing the world rasterized at r (as the study's simulated sensor read a map
of that resolution), the pattern match rasterizes scans at r, and the study's ICP
bins its vectors at 1/r. Output: one row per (resolution, algorithm) with the
columns of DESIGN.md, and the study's two figures.
"""

from __future__ import annotations

import csv
import dataclasses
from collections.abc import Callable
from pathlib import Path


from lidarslam import metrics
from lidarslam.config import Config
from lidarslam.io._files import atomic_write
from lidarslam.pipeline import STUDY_MATCHERS, track
from lidarslam.sim import simulate

COLUMNS = ["resolution", "algorithm", "delta_e", "ate_rmse", "ms_per_scan", "lost"]


def experiment_config(config: Config, resolution: float) -> Config:
    """The configuration of one point of the sweep."""
    sw = config.sweep
    lidar = dataclasses.replace(
        config.lidar,
        beams=sw.beams,
        noise_std=sw.noise_std,
        raster_cells_per_m=resolution if sw.rasterize_world else 0.0,
    )
    search = sw.window_cells / resolution if sw.window_cells > 0 else sw.search_distance
    return dataclasses.replace(
        config,
        lidar=lidar,
        sim=dataclasses.replace(config.sim, world=sw.world, heading="fixed"),
        pattern=dataclasses.replace(config.pattern, cells_per_m=resolution, search_distance=search),
        study_icp=dataclasses.replace(config.study_icp, bins_per_m=resolution),
    )


def run_sweep(
    config: Config,
    *,
    seed: int = 0,
    on_row: Callable[[dict], None] | None = None,
    on_scan: Callable[[], None] | None = None,
) -> list[dict]:
    """Rows of the sweep table (dicts with COLUMNS, plus `ms_per_scan_p95` and `ate_max`).

    ``ms_per_scan`` is the median time to match one scan; ``lost`` is 1 when the
    position error ever exceeds ``sweep.lost_threshold``."""
    for a in config.sweep.algorithms:
        if a not in STUDY_MATCHERS:
            raise ValueError(f"unknown sweep algorithm {a!r} (known: {', '.join(STUDY_MATCHERS)})")
    rows = []
    for res in config.sweep.cells_per_m:
        if res <= 0:
            raise ValueError(f"[sweep] cells_per_m must be > 0, got {res}")
        cfg = experiment_config(config, res)
        sim = simulate(cfg, seed)
        for algorithm in config.sweep.algorithms:
            result = track(sim.scans, algorithm, cfg, progress=(lambda _k: on_scan()) if on_scan else None)
            ev = metrics.evaluate(result.trajectory, sim.ground_truth, max_dt=config.run.max_dt)
            timing = metrics.timing_stats(result.seconds_per_scan[1:])
            row = {
                "resolution": res,
                "algorithm": algorithm,
                "delta_e": ev["delta_e"],
                "ate_rmse": ev["ate_rmse"],
                "ms_per_scan": timing["ms_per_scan_median"],  # the median: robust to a busy machine
                "lost": int(ev["ate_max"] > config.sweep.lost_threshold),
                "ms_per_scan_p95": timing["ms_per_scan_p95"],
                "ate_max": ev["ate_max"],
            }
            rows.append(row)
            if on_row:
                on_row(row)
    return rows


def write_sweep_csv(path: str | Path, rows: list[dict]) -> None:
    with atomic_write(path) as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(COLUMNS)
        for r in rows:
            w.writerow(
                [
                    f"{r['resolution']:g}",
                    r["algorithm"],
                    f"{r['delta_e']:.6f}",
                    f"{r['ate_rmse']:.6f}",
                    f"{r['ms_per_scan']:.4f}",
                    r["lost"],
                ]
            )


def scans_per_sweep(config: Config) -> int:
    """How many scans a sweep matches in all (for a progress bar)."""
    from lidarslam.sim import drive, get_world

    w = get_world(config.sweep.world)
    poses, _ = drive(w.path, speed=config.sim.speed, rate=config.sim.rate, heading="fixed", laps=config.sim.laps)
    return len(poses) * len(config.sweep.cells_per_m) * len(config.sweep.algorithms)


__all__ = ["COLUMNS", "experiment_config", "run_sweep", "scans_per_sweep", "write_sweep_csv"]
