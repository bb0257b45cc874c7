"""A short simulated log for the API tests: the first scans of the simulated room, the
robot turning along its path, a 360-beam lidar (cheap, and its loops close)."""

from __future__ import annotations

import dataclasses

from lidarslam.config import Config
from lidarslam.sim import simulate
from lidarslam.types import Scan, Trajectory


def room(seed: int, scans: int) -> tuple[Config, list[Scan], Trajectory]:
    """The configuration, the first ``scans`` scans and their ground truth."""
    cfg = Config()
    cfg = dataclasses.replace(
        cfg,
        lidar=dataclasses.replace(cfg.lidar, beams=360),
        sim=dataclasses.replace(cfg.sim, world="room", heading="follow"),
    )
    sim = simulate(cfg, seed=seed)
    gt = Trajectory(sim.ground_truth.timestamps[:scans], sim.ground_truth.poses[:scans])
    return cfg, sim.scans[:scans], gt
