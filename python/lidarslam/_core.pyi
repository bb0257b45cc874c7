"""Type stubs of the compiled core. Private: use the wrappers in lidarslam.* instead."""

import numpy as np
import numpy.typing as npt

__version__: str

class MatchResult:
    pose: tuple[float, float, float]
    score: float
    iterations: int
    converged: bool
    covariance: list[list[float]] | None

def cast_rays(
    segments: npt.NDArray[np.float64],
    circles: npt.NDArray[np.float64],
    poses: npt.NDArray[np.float64],
    angles: npt.NDArray[np.float64],
    max_range: float,
    resolution: float | None = None,
) -> npt.NDArray[np.float64]: ...
def pattern_match(
    previous: npt.NDArray[np.float64],
    current: npt.NDArray[np.float64],
    resolution: float,
    search_distance: float,
    initial: tuple[float, float, float] = (0.0, 0.0, 0.0),
    naive: bool = False,
) -> MatchResult: ...
def study_icp(
    previous: npt.NDArray[np.float64],
    current: npt.NDArray[np.float64],
    bin_size: float,
    top_bins: int = 5,
    initial: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> MatchResult: ...
def occupancy_map(
    poses: npt.NDArray[np.float64],
    points: npt.NDArray[np.float64],
    offsets: npt.NDArray[np.int64],
    resolution: float,
    margin: float = 1.0,
    p_hit: float = 0.7,
    p_miss: float = 0.4,
    p_clamp: float = 0.98,
) -> tuple[npt.NDArray[np.float32], tuple[float, float]]: ...
def optimize_g2o(text: str, max_iterations: int = 100) -> tuple[str, dict[str, float | int | bool]]: ...

class Slam:
    """Odometry-free SLAM; keyword options are the keys of the [slam] config section (but max_range)."""

    def __init__(self, **options: float | int | bool | str) -> None: ...
    def add_scan(
        self, stamp: float, points: npt.NDArray[np.float64], odometry: tuple[float, float, float] | None = None
    ) -> tuple[float, float, float]: ...
    def finish(self) -> None: ...
    def trajectory(self) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]: ...
    def stats(self) -> dict[str, float | int]: ...
    def graph_g2o(self) -> str: ...
