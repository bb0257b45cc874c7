"""A SLAM system saved to a file and resumed with a new log (``run --save-state`` and
``run --resume``, ``Slam.save_state`` and ``Slam.resume``).

The file is the core's (``crates/lidarslam-core/src/pipeline/state.rs``): versioned,
checksummed, checked on load. It holds the map (every node's returns, the pose graph,
the submaps' members) and each scan's pose, but not each scan's returns: the saved
part of a resumed run's map is drawn from its nodes' returns (the scans the motion
filter kept), within the map's range of the base rather than of the laser.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lidarslam import _core
from lidarslam.config import Config, slam_settings
from lidarslam.errors import InputError
from lidarslam.io._files import atomic_write, check_readable

PathLike = str | os.PathLike[str]


def check_state_path(path: PathLike, option: str = "--save-state") -> Path:
    """A place a state file can be written, checked before any work: not a folder, in a
    folder that exists."""
    p = Path(path)
    if p.is_dir():
        raise InputError(f"{option}: is a directory, not a file", p)
    if not p.parent.is_dir():
        raise InputError(f"{option}: no such folder {p.parent}", p)
    if not os.access(p.parent, os.W_OK):
        raise InputError(f"{option}: the folder {p.parent} is not writable", p)
    return p


def write_state(path: PathLike, state: bytes) -> None:
    """Writes a state file atomically (the old one stays until the new one is complete)."""
    p = Path(path)
    try:
        with atomic_write(p, binary=True, gz=False) as f:
            f.write(state)
    except OSError as e:
        raise InputError(f"cannot write the state: {e.strerror or e}", p) from None


def _differences(keys: dict[str, Any], given: dict[str, Any], saved: dict[str, Any], prefix: str = "") -> list[str]:
    """The keys of ``keys`` (a nested table of overrides) whose effective values in
    ``given`` differ from ``saved``'s."""
    out = []
    for key, value in keys.items():
        path = f"{prefix}{key}"
        if isinstance(value, dict):
            out += _differences(value, given.get(key) or {}, saved.get(key) or {}, path + ".")
        elif given.get(key) != saved.get(key):
            out.append(f"{path} = {given.get(key)!r} (saved: {saved.get(key)!r})")
    return out


@dataclass
class Resumed:
    """A core system read from a state file, and what the saved part holds."""

    core: Any  # _core.Slam
    scans: int  # scans of the saved run (the first of the trajectory)
    nodes: int  # pose-graph nodes of the saved run
    # The configuration given, its [slam] table the saved one: what the Python side
    # (its range filters, the map's range) must use, as the core does.
    config: Config

    def map_input(self, map_range: float) -> tuple[np.ndarray, list[np.ndarray]]:
        """The saved part of the map: each saved node's pose now and its returns within
        ``map_range`` (base frame)."""
        poses = np.asarray(self.core.node_poses())[: self.nodes]
        points = []
        for k in range(self.nodes):
            p = np.asarray(self.core.node_points(k))
            if np.isfinite(map_range):
                p = p[np.hypot(p[:, 0], p[:, 1]) < map_range]
            points.append(p)
        return poses, points


def resume(path: PathLike, config: Config) -> Resumed:
    """The system saved at ``path``. ``config``'s ``[slam]`` overrides, if any, must
    agree with the saved options (the saved ones are kept: a map cannot change its cell
    size or its submaps midway); a damaged, wrong or old file is an InputError naming it."""
    p = check_readable(path)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise InputError(f"cannot read: {e.strerror or e}", p) from None
    try:
        core = _core.Slam.resume(data)
    except _core.InputError as e:
        raise InputError(str(e), p) from None
    if config.slam:
        differ = _differences(config.slam, slam_settings(config), core.options())
        if differ:
            raise InputError(
                f"the configuration's [slam] differs from the saved system's: {differ[0]}; a resumed map keeps "
                "its options (drop the key, or start a new map)",
                p,
            )
    stamps, _ = core.trajectory()
    return Resumed(core, len(stamps), len(core.node_stamps()), dataclasses.replace(config, slam=dict(core.options())))
