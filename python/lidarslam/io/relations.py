"""Relations files of the SLAM benchmark of Kümmerle et al. (2009).

Each line is ``t1 t2 x y z roll pitch yaw``: the pose of the scan stamped ``t2``
expressed in the frame of the scan stamped ``t1`` (metres, radians; z, roll and
pitch are 0 in the planar files). ``#`` comments and blank lines are skipped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lidarslam.errors import InputError
from lidarslam.io._files import PathLike, iter_records

_FIELDS = ("t1", "t2", "x", "y", "z", "roll", "pitch", "yaw")


@dataclass
class Relations:
    """Relative-pose ground truth: relation ``k`` is pose(t2[k]) in the frame of pose(t1[k])."""

    t1: np.ndarray
    t2: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray

    def __len__(self) -> int:
        return len(self.t1)

    @property
    def poses(self) -> np.ndarray:
        """The relative poses as an ``(N, 3)`` array ``(x, y, yaw)``."""
        return np.column_stack((self.x, self.y, self.yaw))


def read_relations(path: PathLike) -> Relations:
    """Read a relations file; InputError (file and line) for malformed lines or no relations."""
    rows: list[tuple[float, float, float, float, float]] = []
    for lineno, fields in iter_records(path, _FIELDS):
        values = []
        for name, tok in zip(_FIELDS, fields):
            try:
                v = float(tok)
            except ValueError:
                raise InputError(f"{name} is not a number: {tok!r}", path, lineno) from None
            if not math.isfinite(v):
                raise InputError(f"{name} is not finite: {tok!r}", path, lineno)
            values.append(v)
        t1, t2, x, y, _z, _roll, _pitch, yaw = values
        rows.append((t1, t2, x, y, yaw))
    if not rows:
        raise InputError("no relations in the file", path)
    a = np.array(rows, dtype=np.float64)
    return Relations(a[:, 0], a[:, 1], a[:, 2], a[:, 3], a[:, 4])
