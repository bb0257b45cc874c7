"""An occupancy grid as map_server stores it: what :meth:`lidarslam.Slam.map` and
:func:`lidarslam.run` give, and what ``map.pgm`` / ``map.yaml`` hold."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lidarslam.io.mapfile import (
    FREE_THRESH,
    OCCUPIED_THRESH,
    UNKNOWN,
    probabilities_to_pixels,
    read_pgm_yaml,
    write_map_pixels,
)


@dataclass(frozen=True)
class OccupancyMap:
    """``pixels[row, col]`` (H, W) uint8, row 0 the lowest y: map_server grey values
    (0 black = surely occupied, 254 = surely free, 205 = unknown; occupancy
    p = (255 - v) / 255). Cell (row, col) covers x in ``origin[0] + col * cell_m`` plus
    one cell, y likewise from ``origin[1]`` by row.

    >>> m = OccupancyMap(np.full((2, 3), 205, np.uint8), 0.05, (-1.0, 2.0))
    >>> m.shape, m.extent
    ((2, 3), (-1.0, -0.85, 2.0, 2.1))
    """

    pixels: np.ndarray
    cell_m: float
    origin: tuple[float, float]

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.pixels.shape[0]), int(self.pixels.shape[1]))

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) in metres: matplotlib's ``imshow(m.pixels,
        origin="lower", extent=m.extent, cmap="gray")`` draws the map in world units."""
        h, w = self.shape
        x0, y0 = self.origin
        return (x0, x0 + w * self.cell_m, y0, y0 + h * self.cell_m)

    @property
    def unknown(self) -> np.ndarray:
        """(H, W) bool: cells no beam reached."""
        return self.pixels == UNKNOWN

    @property
    def occupancy(self) -> np.ndarray:
        """(H, W) float32 occupancy probability, NaN where unknown."""
        p = (255.0 - self.pixels.astype(np.float32)) / 255.0
        p[self.unknown] = np.nan
        return p

    @property
    def occupied(self) -> np.ndarray:
        """(H, W) bool: cells map_server takes for obstacles (p above ``map.yaml``'s
        ``occupied_thresh``)."""
        return ~self.unknown & ((255.0 - self.pixels) / 255.0 > OCCUPIED_THRESH)

    @property
    def free(self) -> np.ndarray:
        """(H, W) bool: cells map_server takes for free space (p below ``free_thresh``)."""
        return ~self.unknown & ((255.0 - self.pixels) / 255.0 < FREE_THRESH)

    def occupied_points(self, threshold: float = OCCUPIED_THRESH) -> np.ndarray:
        """(N, 2): the centres of the cells whose occupancy exceeds ``threshold`` (by
        default the :attr:`occupied` ones), world frame (metres)."""
        rows, cols = np.nonzero(~self.unknown & ((255.0 - self.pixels) / 255.0 > threshold))
        centres = np.column_stack(((cols + 0.5) * self.cell_m, (rows + 0.5) * self.cell_m)) + self.origin
        return np.ascontiguousarray(centres, dtype=np.float64)

    @classmethod
    def load(cls, yaml_path: str | os.PathLike[str]) -> OccupancyMap:
        """A map_server map (``map.yaml`` and its image), as :func:`read_pgm_yaml`
        reads it; bad files raise InputError naming them."""
        probabilities, resolution, origin = read_pgm_yaml(yaml_path)
        return cls(probabilities_to_pixels(probabilities), float(resolution), (float(origin[0]), float(origin[1])))

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """(row, col) of the cell holding the world point (x, y); it may lie outside."""
        return (int(np.floor((y - self.origin[1]) / self.cell_m)), int(np.floor((x - self.origin[0]) / self.cell_m)))

    def save(self, yaml_path: str | os.PathLike[str]) -> Path:
        """Writes the map_server pair: ``yaml_path`` and the PGM beside it (same name,
        ``.pgm``), each atomically. Returns the PGM's path."""
        yml = Path(yaml_path)
        pgm = yml.with_suffix(".pgm")
        write_map_pixels(pgm, yml, self.pixels, self.cell_m, self.origin)
        return pgm
