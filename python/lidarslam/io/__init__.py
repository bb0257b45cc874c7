"""Readers and writers for the file formats lidarslam reads and writes.

Pure Python + numpy. Every reader raises :class:`lidarslam.errors.InputError`
(naming the file and, for text, the line) for bad input; every writer writes
atomically.
"""

from lidarslam.io.carmen import flaser_angles, read_carmen, read_carmen_poses, write_carmen
from lidarslam.io.mapfile import read_pgm_yaml, write_map_pixels, write_pgm_yaml
from lidarslam.io.relations import Relations, read_relations
from lidarslam.io.rosbag import BagInfo, BagScans, bag_info, read_bag
from lidarslam.io.tum import read_tum, write_tum

__all__ = [
    "BagInfo",
    "BagScans",
    "Relations",
    "bag_info",
    "flaser_angles",
    "read_carmen",
    "read_carmen_poses",
    "read_bag",
    "read_pgm_yaml",
    "read_relations",
    "read_tum",
    "write_carmen",
    "write_map_pixels",
    "write_pgm_yaml",
    "write_tum",
]
