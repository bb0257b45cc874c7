"""`python -m lidarslam`: the command line."""

from lidarslam._entry import entry

entry()
