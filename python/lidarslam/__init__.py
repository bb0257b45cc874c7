"""lidarslam: odometry-free 2D lidar SLAM with a Rust core.

The compiled core (``lidarslam._core``) is loaded lazily, so the pure-Python parts
(readers, metrics, plots) import without it.
"""

from __future__ import annotations

__all__ = ["InputError", "Scan", "Trajectory", "__version__"]


def __getattr__(name: str):  # noqa: ANN202 - no typing import here (see below)
    # Everything is loaded on first use: importing the package runs nothing, so the
    # command line's entry point (lidarslam._entry) takes over Ctrl-C before anything
    # slow is imported (numpy for Scan and Trajectory, importlib.metadata and typing
    # for the version).
    if name in ("Scan", "Trajectory"):
        from lidarslam import types

        return getattr(types, name)
    if name == "InputError":
        from lidarslam.errors import InputError

        return InputError
    if name == "__version__":
        from importlib import metadata

        try:
            return metadata.version("lidarslam")
        except metadata.PackageNotFoundError:  # running from a source tree
            return "0.0.0+source"
    raise AttributeError(f"module 'lidarslam' has no attribute {name!r}")
