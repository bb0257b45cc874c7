"""TUM trajectory files: ``timestamp x y z qx qy qz qw``, one pose per line.

Planar poses are written with ``z = 0`` and the yaw-only quaternion
``(0, 0, sin(theta/2), cos(theta/2))``. Reading takes the yaw of any quaternion
(normalized first), so files from other tools (evo, ROS) read too.
"""

from __future__ import annotations

import math

import numpy as np

from lidarslam.errors import InputError
from lidarslam.io._files import PathLike, atomic_write, iter_records
from lidarslam.types import Trajectory

HEADER = "# timestamp x y z qx qy qz qw"
_FIELDS = ("timestamp", "x", "y", "z", "qx", "qy", "qz", "qw")


def _fmt(v: float) -> str:
    # repr() is the shortest string that parses back to the same double.
    return repr(float(v))


def write_tum(path: PathLike, traj: Trajectory, *, header: bool = True, comments: tuple[str, ...] = ()) -> None:
    """Write ``traj`` as a TUM file, atomically.

    Timestamps get 9 decimals; positions and quaternions are written exactly
    (shortest round-trip form). ``comments`` are written after the header, each as a
    ``#`` line. Raises ValueError for non-finite values.
    """
    t = np.asarray(traj.timestamps, dtype=np.float64)
    p = np.asarray(traj.poses, dtype=np.float64).reshape(-1, 3)
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(p))):
        bad = int(np.flatnonzero(~(np.isfinite(t) & np.isfinite(p).all(axis=1)))[0])
        raise ValueError(f"trajectory pose {bad} is not finite: t={t[bad]}, pose={p[bad]}")
    half = 0.5 * p[:, 2]
    qz, qw = np.sin(half), np.cos(half)
    with atomic_write(path, gz=False) as f:
        if header:
            f.write(HEADER + "\n")
        for c in comments:
            f.write("# " + " ".join(c.split()) + "\n")
        for i in range(len(t)):
            f.write(
                f"{t[i]:.9f} {_fmt(p[i, 0])} {_fmt(p[i, 1])} 0.0 0.0 0.0 "
                f"{_fmt(qz[i])} {_fmt(qw[i])}\n"
            )


def read_tum(path: PathLike) -> Trajectory:
    """Read a TUM file into a planar Trajectory (z, roll and pitch are dropped).

    Blank lines and ``#`` comments are skipped. Raises InputError naming the file and
    line for a wrong field count, a non-number, a non-finite value or a zero
    quaternion, and for a file without poses.
    """
    stamps: list[float] = []
    poses: list[tuple[float, float, float]] = []
    for lineno, fields in iter_records(path, _FIELDS):
        try:
            v = [float(x) for x in fields]
        except ValueError:
            bad = next(x for x in fields if not _is_float(x))
            raise InputError(f"not a number: {bad!r}", path, lineno) from None
        if not all(math.isfinite(x) for x in v):
            raise InputError("non-finite value", path, lineno)
        t, x, y, _z, qx, qy, qz, qw = v
        n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
        if n == 0.0:
            raise InputError("zero quaternion", path, lineno)
        qx, qy, qz, qw = qx / n, qy / n, qz / n, qw / n
        yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        stamps.append(t)
        poses.append((x, y, yaw))
    if not poses:
        raise InputError("no poses in the file", path)
    return Trajectory(np.array(stamps), np.array(poses))


def _is_float(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True
