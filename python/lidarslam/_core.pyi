"""Type stubs of the compiled core. Private: use the wrappers in lidarslam.* instead."""

from typing import Literal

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
def occupancy_pixels(
    poses: npt.NDArray[np.float64],
    points: npt.NDArray[np.float64],
    offsets: npt.NDArray[np.int64],
    resolution: float,
    margin: float = 1.0,
    p_hit: float = 0.7,
    p_miss: float = 0.4,
    p_clamp: float = 0.98,
) -> tuple[npt.NDArray[np.uint8], tuple[float, float]]: ...
def optimize_g2o(text: str, max_iterations: int = 100) -> tuple[str, dict[str, float | int | bool]]: ...
def release_free_memory() -> bool: ...

class IcpTarget:
    """A point-to-line ICP target: k-d tree and one line normal per point, built once."""

    def __init__(self, points: npt.NDArray[np.float64], neighbours: int = 5) -> None: ...
    def __len__(self) -> int: ...
    @property
    def scan_ordered(self) -> bool:
        """Points in angular order about the origin (a scan in its sensor frame): searched
        along the scan instead of in a k-d tree; faster, same lines and matches."""

def icp_match(
    target: IcpTarget | npt.NDArray[np.float64],
    scan_points: npt.NDArray[np.float64],
    initial: tuple[float, float, float] = (0.0, 0.0, 0.0),
    *,
    metric: Literal["point_to_line", "point_to_point"] = "point_to_line",
    kernel: Literal["cauchy", "huber", "none"] = "cauchy",
    kernel_scale: float = 0.05,
    max_correspondence_distance: float = 0.5,
    max_iterations: int = 50,
    translation_tolerance: float = 1e-5,
    rotation_tolerance: float = 1e-5,
    prior_weight: tuple[float, float] = (0.0, 0.0),
    prior_fade: float = 0.0,
    neighbours: int = 5,
) -> MatchResult:
    """ICP of ``scan_points`` (M, 2) against ``target`` ((N, 2) points or an IcpTarget)
    from ``initial``: the pose of the scan in the target frame. ``neighbours`` fits the
    target's lines when ``target`` is points. Bad shapes or options raise ValueError."""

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
