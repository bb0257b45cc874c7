"""The simulated lidar: beams, field of view, range limits, Gaussian noise, dropout,
and the resolution at which it sees the world (the study's simulated range sensor
read an occupancy map of a set resolution)."""

from __future__ import annotations

import math

import numpy as np

from lidarslam import _core
from lidarslam.config import LidarConfig, check_section
from lidarslam.sim.world import World


def beam_layout(cfg: LidarConfig) -> tuple[float, float]:
    """``(angle_min, angle_increment)`` in radians: a full circle is split into ``beams``
    equal steps from -pi; a smaller field of view spans ``[-fov/2, +fov/2]`` inclusive."""
    if cfg.beams < 1:
        raise ValueError(f"lidar beams must be >= 1, got {cfg.beams}")
    if not 0.0 < cfg.fov_deg <= 360.0:
        raise ValueError(f"lidar fov_deg must be in (0, 360], got {cfg.fov_deg}")
    fov = math.radians(cfg.fov_deg)
    if cfg.fov_deg == 360.0:
        return -math.pi, fov / cfg.beams
    return -fov / 2.0, (fov / (cfg.beams - 1) if cfg.beams > 1 else 0.0)


def cast(world: World, poses: np.ndarray, cfg: LidarConfig, rng: np.random.Generator) -> np.ndarray:
    """Ranges ``(K, beams)`` seen from ``poses``; ``inf`` where there is no return."""
    check_section("lidar", cfg)
    a0, inc = beam_layout(cfg)
    angles = a0 + inc * np.arange(cfg.beams)
    res = cfg.raster_cells_per_m if cfg.raster_cells_per_m > 0 else None
    ranges = _core.cast_rays(
        world.segment_array(), world.circle_array(), np.ascontiguousarray(poses, dtype=np.float64), angles, cfg.max_range, res
    )
    if cfg.noise_std > 0:
        ranges = ranges + rng.normal(0.0, cfg.noise_std, ranges.shape)
    if cfg.dropout > 0:
        ranges[rng.random(ranges.shape) < cfg.dropout] = np.inf
    ranges[~(ranges < cfg.max_range)] = np.inf
    return ranges
