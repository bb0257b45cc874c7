"""Configuration: small typed dataclasses, defaults in code, TOML files to override them.

``lidarslam config`` prints the effective configuration; ``config/default.toml`` is
that dump for the defaults (a test keeps the two equal). A config file may set any
subset of keys; an unknown section or key, or a value of the wrong type, is an
:class:`~lidarslam.errors.InputError` naming the file.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lidarslam.errors import InputError


@dataclass
class LidarConfig:
    """The simulated lidar (the study's simulated range sensor)."""

    beams: int = 1440  # beams per scan, evenly spaced over the field of view
    fov_deg: float = 360.0  # field of view, degrees (360 = all around)
    max_range: float = 12.0  # metres; beyond it there is no return
    range_min: float = 0.05  # metres; readings below it are no return
    noise_std: float = 0.005  # Gaussian range noise, metres (standard deviation)
    dropout: float = 0.0  # probability that a beam returns nothing
    resolution: float = 0.0  # cells per metre at which the world is rasterized; 0 = exact geometry


@dataclass
class SimConfig:
    """The simulated run: a world, a path through it, a robot."""

    world: str = "room"  # room | corridor | office (see `lidarslam simulate --help`)
    speed: float = 0.5  # robot speed along the path, m/s
    rate: float = 10.0  # scans per second
    heading: str = "fixed"  # fixed (holonomic robot, the study's setting) | follow (turns along the path)
    turn_rate_deg: float = 90.0  # turning speed at corners when heading = follow, deg/s
    laps: int = 1  # times the world's closed path is driven


@dataclass
class PatternConfig:
    """The study's pattern match."""

    resolution: float = 50.0  # cells per metre of the 0/1 matrices
    search_distance: float = 0.15  # farthest motion tried between two scans, metres (per axis)


@dataclass
class StudyIcpConfig:
    """The study's ICP (nearest-neighbour vectors, histogram, mean of the top bins)."""

    resolution: float = 50.0  # histogram bins per metre (bin width = 1 / resolution)
    top_bins: int = 5  # number of most frequent vectors averaged (the study: five)


@dataclass
class MapConfig:
    """The occupancy grid written as map.pgm / map.yaml / map.png."""

    resolution: float = 0.05  # metres per cell (ROS map_server convention)
    p_hit: float = 0.7  # probability a return stands for
    p_miss: float = 0.4  # probability a beam passing through a cell stands for
    p_clamp: float = 0.98  # cell probabilities are clamped to [1 - p_clamp, p_clamp]
    margin: float = 1.0  # free border around the mapped area, metres


@dataclass
class SlamConfig:
    """The full SLAM pipeline (frontend tracking, submaps, loop closure, pose graph)."""

    max_range: float = 80.0  # returns beyond this many metres are not used
    grid_range: float = 30.0  # only returns within this range (metres) enter the grids (submaps, loop closure, the map); farther ones only ICP
    voxel: float = 0.05  # scans and submaps keep one point per voxel of this size, metres
    submap_resolution: float = 0.05  # submap grid cell, metres
    submap_sigma: float = 0.05  # blur of submap hits, metres
    scans_per_submap: int = 40  # nodes per submap
    prediction: str = "per_scan"  # constant-velocity prediction per scan (robust to bursty stamps) or per_second
    correlative: str = "always"  # frontend correlative search: always (before every ICP), or fallback (only when ICP is unsure)
    window_linear: float = 0.15  # frontend search window, metres
    window_angular_deg: float = 10.0  # frontend search window, degrees
    search_range: float = 1000.0  # the frontend search uses returns within this range, metres (ICP uses all)
    icp_max_distance: float = 0.3  # ICP correspondences farther apart are ignored, metres
    icp_kernel_scale: float = 0.05  # ICP Cauchy kernel scale, metres
    icp_min_score: float = 0.7  # below this inlier fraction the frontend searches
    retry_below_score: float = 0.9  # a match scoring below this is searched again in the retry window (0 = never)
    retry_window_linear: float = 0.3  # frontend retry window, metres
    retry_window_angular_deg: float = 25.0  # frontend retry window, degrees
    icp_prior_translation: float = 10.0  # ICP pull toward the prediction, per m^2 (pins degenerate directions)
    icp_prior_rotation: float = 1.0  # ICP pull toward the prediction, per rad^2
    icp_prior_fade: float = 3.0  # the translation pull fades as fade / (fade + the scan's information per m^2) in each direction (0 = no fading)
    min_translation: float = 0.1  # motion filter: a node every this many metres...
    min_rotation_deg: float = 2.0  # ...or degrees...
    max_interval: float = 5.0  # ...or seconds
    loop_closure: bool = True  # search for loop closures
    loop_every: int = 10  # search from every n-th node
    loop_max_distance: float = 12.0  # only submaps whose origin is this close, metres
    loop_window_linear: float = 2.0  # loop-closure search window, metres
    loop_window_angular_deg: float = 30.0  # loop-closure search window, degrees
    loop_wide_linear: float = 5.0  # window when tracking is weak, metres
    loop_wide_angular_deg: float = 45.0  # window when tracking is weak, degrees
    loop_candidate_spacing: int = 1  # the searched submaps are at least this many submaps apart (1 = just the nearest)
    loop_wide_min_score: float = 0.65  # minimum closure score in a window grown beyond the base one
    loop_confirm_within: int = 100  # a grown-window closure needs a second, agreeing one within this many nodes (0 = no)
    loop_confirm_all: bool = True  # every closure that moves the estimate needs that confirmation
    loop_confirm_linear: float = 0.3  # agreement tolerance, metres
    loop_confirm_angular_deg: float = 3.0  # agreement tolerance, degrees
    loop_max_drift_rate: float = 0.05  # a closure moving its node over 0.3 m + this x the path since the last closure needs one to another pass (0 = off)
    loop_window_growth: float = 0.01  # window growth per metre travelled without a closure (up to the wide window)
    weak_tracking_score: float = 0.5  # frontend score below which the wide window is used
    loop_min_score: float = 0.65  # minimum branch-and-bound score of a closure
    loop_min_icp_score: float = 0.75  # minimum ICP inlier fraction of a closure
    loop_min_node_gap: int = 60  # nodes this close to a submap's origin are not searched against it
    loop_max_candidates: int = 3  # at most this many (nearest) submaps searched per node
    loop_max_std: float = 0.02  # closures less certain than this (ICP translational std, metres) are rejected
    loop_max_anisotropy: float = 2.0  # ...and those whose uncertainty is this many times longer one way (corridors)
    loop_min_seen: float = 0.3  # closure scores count only the points where the submap's scans saw, at least this fraction of them (0 = all points count)
    global_every: int = 20  # global search (far beyond the windows, every heading) from every n-th node (0 = off)...
    global_after: int = 100  # ...once this many nodes have passed without a closure
    global_resolution: float = 0.2  # global search's coarse grid cell, metres
    global_angular_deg: float = 180.0  # global search's heading window, degrees (180 = every heading)
    global_min_score: float = 0.6  # minimum coarse score of a global candidate (then verified as a local closure)
    global_drift_rate: float = 0.25  # submaps searched within the local reach plus this x the path since the last closure
    global_spacing: float = 8.0  # globally searched submaps' anchors at least this far apart, metres
    global_max_candidates: int = 48  # at most this many submaps per global search
    global_query_nodes: int = 20  # the global query fuses the node's scan with this many nodes before it
    global_path_margin: float = 5.0  # the node is looked for within this many metres of the submap's own path (0 = its whole extent)
    global_verify_min_score: float = 0.55  # minimum score of a global candidate verified with the node's own scan...
    global_verify_min_icp_score: float = 0.7  # ...and its minimum ICP inlier fraction (the closure then waits for a second one)
    odometry_sigma_xy: float = 0.02  # tracking constraint standard deviation, metres
    odometry_sigma_theta_deg: float = 0.2  # tracking constraint standard deviation, degrees
    closure_sigma_xy: float = 0.05  # loop-closure constraint standard deviation, metres
    closure_sigma_theta_deg: float = 1.0  # loop-closure constraint standard deviation, degrees
    closure_outlier: float = 3.0  # after the final optimization, drop closures whose Mahalanobis error exceeds this (0 = off)
    closure_kernel: float = 2.0  # Huber kernel scale of loop closures (Mahalanobis)
    optimize_every: int = 50  # re-optimize after this many nodes when closures arrived
    iterations: int = 10  # Levenberg-Marquardt iterations of a periodic optimization
    final_iterations: int = 50  # Levenberg-Marquardt iterations of the final optimization


@dataclass
class RunConfig:
    """`lidarslam run` / `demo`."""

    matcher: str = "slam"  # slam (full SLAM) | pattern | study-icp (the study's scan-to-scan matchers)
    max_dt: float = 0.02  # seconds: poses further apart than this in time are not associated


@dataclass
class DemoConfig:
    """`lidarslam demo`: a simulated world where the robot turns and closes loops."""

    world: str = "office"  # the simulated world of the demo
    heading: str = "follow"  # the robot turns along its path (the full SLAM estimates rotation)
    laps: int = 1  # times the path is driven (its rooms and ring corridor already close loops)


@dataclass
class SweepConfig:
    """The study's experiment: precision and runtime against resolution."""

    world: str = "room"  # the simulated world of the experiment (the study's room)
    resolutions: list[float] = field(default_factory=lambda: [50.0 * k for k in range(1, 11)])  # cells per metre
    algorithms: list[str] = field(default_factory=lambda: ["pattern", "study-icp"])  # matchers compared
    rasterize_world: bool = True  # the simulated lidar sees the world rasterized at each resolution, as in the study
    beams: int = 3600  # lidar beams in the experiment (dense: 0.1 degree steps)
    noise_std: float = 0.0  # range noise in the experiment, metres (the study: "the ideal environment")
    search_distance: float = 0.15  # the pattern match's search distance in the experiment, metres
    window_cells: int = 0  # if > 0, the search window is this many cells at every resolution instead
    lost_threshold: float = 1.0  # metres: a run whose position error ever exceeds this has lost track


@dataclass
class Config:
    lidar: LidarConfig = field(default_factory=LidarConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    pattern: PatternConfig = field(default_factory=PatternConfig)
    study_icp: StudyIcpConfig = field(default_factory=StudyIcpConfig)
    slam: SlamConfig = field(default_factory=SlamConfig)
    map: MapConfig = field(default_factory=MapConfig)
    run: RunConfig = field(default_factory=RunConfig)
    demo: DemoConfig = field(default_factory=DemoConfig)
    sweep: SweepConfig = field(default_factory=SweepConfig)


def _check_type(value: Any, default: Any) -> Any:
    """Coerce ``value`` to the type of ``default`` where that is lossless, else raise TypeError."""
    if isinstance(default, bool):
        if isinstance(value, bool):
            return value
    elif isinstance(default, int):
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif isinstance(default, float):
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
    elif isinstance(default, str):
        if isinstance(value, str):
            return value
    elif isinstance(default, list):
        if isinstance(value, list) and default:
            return [_check_type(v, default[0]) for v in value]
        if isinstance(value, list):
            return value
    raise TypeError(f"expected {type(default).__name__}, got {type(value).__name__} {value!r}")


def apply_overrides(config: Config, data: dict[str, Any], source: str = "config") -> Config:
    """Return a copy of ``config`` with the sections/keys of ``data`` replaced."""
    config = dataclasses.replace(config)
    for section, values in data.items():
        if section not in {f.name for f in dataclasses.fields(Config)}:
            raise InputError(f"unknown section [{section}]", source)
        if not isinstance(values, dict):
            raise InputError(f"[{section}] must be a table", source)
        current = getattr(config, section)
        known = {f.name for f in dataclasses.fields(current)}
        changes = {}
        for key, value in values.items():
            if key not in known:
                raise InputError(f"unknown key `{key}` in [{section}] (known: {', '.join(sorted(known))})", source)
            try:
                changes[key] = _check_type(value, getattr(current, key))
            except TypeError as e:
                raise InputError(f"[{section}] {key}: {e}", source) from None
        setattr(config, section, dataclasses.replace(current, **changes))
    return config


def load_config(path: str | Path | None = None) -> Config:
    """The defaults, overridden by the TOML file at ``path`` if given."""
    config = Config()
    if path is None:
        return config
    from lidarslam.io._files import read_text

    text = read_text(path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"not valid TOML: {e}", path) from None
    return apply_overrides(config, data, str(path))


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as TOML")


def _comments(cls: type) -> dict[str, str]:
    """The `# comment` after each field in the class source: the docs of each key."""
    import inspect

    out = {}
    try:
        lines = inspect.getsource(cls).splitlines()
    except (OSError, TypeError):
        return out
    for line in lines:
        s = line.strip()
        if ":" in s and "#" in s and not s.startswith(("#", '"')):
            name = s.split(":", 1)[0].strip()
            out[name] = s.split("#", 1)[1].strip()
    return out


def dump_config(config: Config) -> str:
    """The configuration as TOML, one comment per key."""
    parts = ["# lidarslam configuration: every parameter, with its default.", ""]
    for f in dataclasses.fields(config):
        section = getattr(config, f.name)
        doc = (type(section).__doc__ or "").strip().splitlines()[0]
        parts.append(f"[{f.name}]  # {doc}")
        notes = _comments(type(section))
        for sf in dataclasses.fields(section):
            line = f"{sf.name} = {_toml_value(getattr(section, sf.name))}"
            if sf.name in notes:
                line += f"  # {notes[sf.name]}"
            parts.append(line)
        parts.append("")
    return "\n".join(parts)
