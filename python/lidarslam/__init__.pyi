# The package's public names for type checkers: __init__.py loads them lazily.
from lidarslam.config import Config as Config
from lidarslam.errors import InputError as InputError
from lidarslam.localization import Localizer as Localizer
from lidarslam.localization import localize as localize
from lidarslam.logs import Log as Log
from lidarslam.logs import LogRun as LogRun
from lidarslam.logs import read as read
from lidarslam.logs import run as run
from lidarslam.occupancy_map import OccupancyMap as OccupancyMap
from lidarslam.streaming import Slam as Slam
from lidarslam.types import Scan as Scan
from lidarslam.types import Trajectory as Trajectory

__version__: str
__all__ = ["Config", "InputError", "Localizer", "Log", "LogRun", "OccupancyMap", "Scan", "Slam", "Trajectory", "__version__", "localize", "read", "run"]
