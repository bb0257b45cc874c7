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
    top_bins: int,
    initial: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> MatchResult: ...
def occupancy_map(
    poses: npt.NDArray[np.float64],
    points: npt.NDArray[np.float64],
    offsets: npt.NDArray[np.int64],
    resolution: float,
    margin: float,
    p_hit: float,
    p_miss: float,
    p_clamp: float,
) -> tuple[npt.NDArray[np.float32], tuple[float, float]]: ...
def occupancy_pixels(
    poses: npt.NDArray[np.float64],
    points: npt.NDArray[np.float64],
    offsets: npt.NDArray[np.int64],
    resolution: float,
    margin: float,
    p_hit: float,
    p_miss: float,
    p_clamp: float,
) -> tuple[npt.NDArray[np.uint8], tuple[float, float]]: ...
def optimize_g2o(
    text: str, max_iterations: int = 100, strict: bool = False, method: str = "dogleg"
) -> tuple[str, dict[str, float | int | bool | str | None]]:
    """Optimizes a g2o 2D pose graph; (optimized text, report). ``method`` is "dogleg"
    or "levenberg-marquardt" (ValueError otherwise). The report's
    ``skipped_lines`` counts lines with unknown tags (``first_skipped``: "line N: TAG"
    or None); ``strict`` makes them a parse error. Interruptible (KeyboardInterrupt)."""
def release_free_memory() -> bool: ...
def request_interrupt() -> None: ...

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
    neighbours: int = 5,
    **options: float | int | str,
) -> MatchResult:
    """ICP of ``scan_points`` (M, 2) against ``target`` ((N, 2) points or an IcpTarget)
    from ``initial``: the pose of the scan in the target frame. ``options`` are the core's
    ICP options by their TOML keys (``metric``, ``kernel``, ``kernel_scale_m``,
    ``max_correspondence_m``, ``max_iterations``, ``translation_tolerance_m``,
    ``rotation_tolerance_rad``, ``prior_translation``, ``prior_rotation``,
    ``prior_fade``; documented in ``crates/lidarslam-core/src/matching/icp/options.rs``:
    all are settable here, though the SLAM's own ICP tables are internal), the others at
    their defaults.
    ``neighbours`` fits the target's lines when ``target`` is points. Bad shapes raise
    ValueError, bad options InputError."""

Table = dict[str, "float | int | bool | str | list[float] | Table"]

class InputError(ValueError):
    """Bad input data or a bad option value (the message names the option's key path)."""

class IoError(OSError):
    """Reading or writing a file failed."""

class NumericalError(ArithmeticError):
    """A numerical failure where there should be none."""

class InternalError(RuntimeError):
    """A bug in lidarslam (e.g. a background thread that panicked)."""

def slam_options(table: Table | None = None) -> Table:
    """The effective [slam] options (every public key, defaults filled in: the keys
    ``lidarslam config`` writes) from ``table``'s overrides (nested dicts, the TOML
    keys), checked: raises InputError naming the key (an internal one too)."""

def slam_config_toml(table: Table | None = None) -> str:
    """The effective [slam] options as TOML, every public key with its documentation."""

class Slam:
    """Odometry-free SLAM; ``options`` is the [slam] table's overrides (nested dicts, as
    in the TOML file: ``{"loop_closure": {"enabled": False}}``)."""

    def __init__(self, options: Table | None = None) -> None: ...
    def add_scan(
        self, stamp: float, points: npt.NDArray[np.float64], odometry: tuple[float, float, float] | None = None
    ) -> tuple[float, float, float]: ...
    def optimize(self) -> None: ...
    def finish(self) -> None: ...
    def trajectory(self) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]: ...
    def stats(self) -> dict[str, float | int]: ...
    def graph_g2o(self) -> str: ...
    def node_stamps(self) -> npt.NDArray[np.float64]: ...
    def save_state(self) -> bytes: ...
    @staticmethod
    def resume(state: bytes) -> Slam: ...
    def options(self) -> Table: ...
    def node_poses(self) -> npt.NDArray[np.float64]: ...
    def node_points(self, k: int) -> npt.NDArray[np.float64]: ...
    def submap_count(self) -> int: ...
    def submap(self, s: int) -> tuple[tuple[float, float, float], npt.NDArray[np.float64], bool]: ...
    def closures(self) -> npt.NDArray[np.int64]: ...

class Localizer:
    """Tracks scans on a fixed map whose occupied places are ``map_points`` (N, 2); finds
    the robot on it by a global search when its pose is not known."""

    def __init__(self, map_points: npt.NDArray[np.float64], options: Table | None = None) -> None: ...
    def set_pose(self, stamp: float, pose: tuple[float, float, float]) -> None: ...
    def add_scan(
        self, stamp: float, points: npt.NDArray[np.float64]
    ) -> tuple[float, float, float, float, bool, bool]: ...
    def stats(self) -> dict[str, int]: ...
