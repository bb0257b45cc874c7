"""What the streaming classes (`lidarslam.Slam`, `lidarslam.Localizer`) accept as a scan
and a pose, checked: a bad value is an InputError that names it."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from lidarslam.errors import InputError
from lidarslam.types import Scan


def checked_pose(value: Any, what: str) -> tuple[float, float, float]:
    """``value`` as a finite (x, y, theta)."""
    try:
        x, y, th = (float(v) for v in value)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be (x, y, theta), got {value!r}") from None
    if not all(math.isfinite(v) for v in (x, y, th)):
        raise InputError(f"{what} must be finite, got {value!r}")
    return (x, y, th)


def scan_returns(
    ranges: npt.ArrayLike, angle_min: float, angle_increment: float, stamp: float, range_min: float, range_max: float
) -> np.ndarray:
    """A LaserScan's returns as points (N, 2) in the laser frame (see `Scan`)."""
    r = np.asarray(ranges, dtype=np.float64)
    if r.ndim != 1:
        raise InputError(f"ranges must be a 1-D array, got shape {r.shape}")
    for name, v in (("angle_min", angle_min), ("angle_increment", angle_increment), ("stamp", stamp)):
        if not math.isfinite(float(v)):
            raise InputError(f"{name} must be finite, got {v!r}")
    if math.isnan(float(range_min)) or math.isnan(float(range_max)):
        raise InputError(f"range_min and range_max must be numbers, got {range_min!r}, {range_max!r}")
    return Scan(float(stamp), r, float(angle_min), float(angle_increment), float(range_min), float(range_max)).points()


def checked_points(points: npt.ArrayLike, stamp: float) -> np.ndarray:
    """``points`` as an (N, 2) float array (an empty one for no returns), ``stamp`` finite."""
    p = np.asarray(points, dtype=np.float64)
    if p.size == 0:
        p = p.reshape(0, 2)
    if p.ndim != 2 or p.shape[1] != 2:
        raise InputError(f"points must be an (N, 2) array, got shape {p.shape}")
    if not math.isfinite(float(stamp)):
        raise InputError(f"stamp must be finite, got {stamp!r}")
    return p
