"""Plain data types shared by the readers, the pipeline and the evaluation."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Scan:
    """One planar laser scan, as a sensor reports it.

    ``ranges[i]`` is measured along ``angle_min + i * angle_increment`` (radians,
    counter-clockwise, 0 = the laser's forward axis). A reading that is not finite,
    below ``range_min`` or at/above ``range_max`` is "no return".
    ``odometry`` is the robot's odometry pose (x, y, theta) if the log has one;
    the SLAM pipeline ignores it unless asked to use it. ``seq`` is the sensor's
    message sequence number where the log has one (ROS1 ``header.seq``).
    """

    timestamp: float
    ranges: np.ndarray
    angle_min: float
    angle_increment: float
    range_min: float = 0.0
    range_max: float = float("inf")
    odometry: tuple[float, float, float] | None = None
    seq: int | None = None

    @property
    def angles(self) -> np.ndarray:
        return self.angle_min + self.angle_increment * np.arange(len(self.ranges))

    def valid(self) -> np.ndarray:
        r = self.ranges
        return np.isfinite(r) & (r >= self.range_min) & (r < self.range_max) & (r > 0.0)

    def points(self) -> np.ndarray:
        """Valid returns as an (N, 2) array in the laser frame (metres)."""
        ok = self.valid()
        a = self.angles[ok]
        r = self.ranges[ok]
        return np.column_stack((r * np.cos(a), r * np.sin(a)))


@dataclass
class Trajectory:
    """Timestamped planar poses: ``poses[i] = (x, y, theta)`` at ``timestamps[i]``."""

    timestamps: np.ndarray
    poses: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    def __post_init__(self) -> None:
        self.timestamps = np.asarray(self.timestamps, dtype=np.float64).reshape(-1)
        self.poses = np.asarray(self.poses, dtype=np.float64).reshape(-1, 3)
        if len(self.timestamps) != len(self.poses):
            raise ValueError(
                f"trajectory has {len(self.timestamps)} timestamps but {len(self.poses)} poses"
            )

    def __len__(self) -> int:
        return len(self.timestamps)

    def in_time_order(self) -> Trajectory:
        """The same poses sorted by timestamp (stable: equal stamps keep their order).
        A trajectory is in the order its scans were tracked, which is the sensor's
        order; a log's timestamps need not increase along it."""
        order = np.argsort(self.timestamps, kind="stable")
        return Trajectory(self.timestamps[order], self.poses[order])

    @property
    def duration(self) -> float:
        """Seconds between the earliest and the latest timestamp (0 if empty)."""
        return float(np.ptp(self.timestamps)) if len(self.timestamps) else 0.0
