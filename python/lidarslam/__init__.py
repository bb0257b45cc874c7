"""lidarslam: odometry-free 2D lidar SLAM with a Rust core.

The compiled core (``lidarslam._core``) is loaded lazily, so the pure-Python parts
(readers, metrics, plots) import without it.
"""

from __future__ import annotations

__all__ = ["Config", "InputError", "Localizer", "Log", "LogRun", "OccupancyMap", "Scan", "Slam", "Trajectory", "__version__", "localize", "read", "run"]

# Public name -> the module that defines it.
_HOMES = {
    "Scan": "types",
    "Trajectory": "types",
    "InputError": "errors",
    "Config": "config",
    "Slam": "streaming",
    "Localizer": "localization",
    "localize": "localization",
    "OccupancyMap": "occupancy_map",
    "Log": "logs",
    "LogRun": "logs",
    "read": "logs",
    "run": "logs",
}


def __getattr__(name: str):  # noqa: ANN202 - no typing import here (see below)
    # Everything is loaded on first use: importing the package runs nothing, so the
    # command line's entry point (lidarslam._entry) takes over Ctrl-C before anything
    # slow is imported (numpy for Scan and Trajectory, importlib.metadata and typing
    # for the version).
    if name in _HOMES:
        import importlib

        return getattr(importlib.import_module(f"lidarslam.{_HOMES[name]}"), name)
    if name == "__version__":
        from importlib import metadata

        try:
            return metadata.version("lidarslam")
        except metadata.PackageNotFoundError:  # running from a source tree
            return "0.0.0+source"
    raise AttributeError(f"module 'lidarslam' has no attribute {name!r}")
