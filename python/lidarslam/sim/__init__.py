"""The study's simulated environment, made real: worlds, a robot path, a lidar model.

``simulate(config, seed)`` drives the world's closed path and scans it; the same
configuration and seed give the same scans, bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lidarslam.config import Config, check_section
from lidarslam.sim.lidar import beam_layout, cast
from lidarslam.sim.path import drive
from lidarslam.sim.world import WORLDS, World, get_world
from lidarslam.types import Scan, Trajectory

MAX_RANGES = 200_000_000  # ranges a simulation may hold (1.6 GB of float64)

__all__ = ["WORLDS", "Simulation", "World", "beam_layout", "drive", "get_world", "simulate"]


@dataclass
class Simulation:
    world: World
    scans: list[Scan]
    ground_truth: Trajectory


def simulate(config: Config, seed: int = 0) -> Simulation:
    """Scans and ground truth of a robot driving ``config.sim.world``'s path."""
    sim, lidar = config.sim, config.lidar
    check_section("sim", sim)  # [lidar] is checked by `cast`, before any ray
    world = get_world(sim.world)
    poses, stamps = drive(
        world.path, speed=sim.speed, rate=sim.rate, heading=sim.heading, turn_rate_deg=sim.turn_rate_deg, laps=sim.laps
    )
    if len(poses) * lidar.beams > MAX_RANGES:
        raise ValueError(
            f"the simulation would hold {len(poses)} scans x {lidar.beams} beams, more than "
            f"{MAX_RANGES:.0e} ranges: lower [sim] laps or rate, or [lidar] beams"
        )
    rng = np.random.default_rng(seed)
    ranges = cast(world, poses, lidar, rng)
    a0, inc = beam_layout(lidar)
    scans = [
        Scan(
            timestamp=float(t),
            ranges=r,
            angle_min=a0,
            angle_increment=inc,
            range_min=lidar.range_min,
            range_max=lidar.max_range,
        )
        for t, r in zip(stamps, ranges)
    ]
    return Simulation(world, scans, Trajectory(stamps, poses))
