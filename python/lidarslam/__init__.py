"""lidarslam: odometry-free 2D lidar SLAM with a Rust core.

The compiled core (``lidarslam._core``) is loaded lazily, so the pure-Python parts
(readers, metrics, plots) import without it.
"""

from __future__ import annotations

from importlib import metadata as _metadata

from typing import TYPE_CHECKING, Any

from lidarslam.errors import InputError

if TYPE_CHECKING:
    from lidarslam.types import Scan, Trajectory

try:
    __version__ = _metadata.version("lidarslam")
except _metadata.PackageNotFoundError:  # running from a source tree
    __version__ = "0.0.0+source"

__all__ = ["InputError", "Scan", "Trajectory", "__version__"]


def __getattr__(name: str) -> Any:
    # Scan and Trajectory load numpy: lazily, so that the command line's entry point
    # (lidarslam._entry) can take over Ctrl-C before anything slow is imported.
    if name in ("Scan", "Trajectory"):
        from lidarslam import types

        return getattr(types, name)
    raise AttributeError(f"module 'lidarslam' has no attribute {name!r}")
