"""Configuration: TOML files override the defaults.

The ``[slam]`` table (the full SLAM pipeline, nested as ``[slam.frontend]``,
``[slam.loop_closure]``, ...) is defined once, in the Rust core, with every option's
doc, default and check: :attr:`Config.slam` holds the file's overrides as nested dicts,
the core fills in the defaults and checks them (:func:`slam_settings`). What is
Python's own (the simulator, the map files, the commands) is small typed dataclasses
here, each with its check.

``lidarslam config`` prints the effective configuration; ``config/default.toml`` is
that dump for the defaults (a test keeps the two equal). A config file may set any
subset of keys; an unknown section or key, an internal ``[slam]`` constant (one the
core declares ``internal``: not in the dump), a value of the wrong type or out of its
range is an :class:`~lidarslam.errors.InputError` naming the file and the key.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import math
import os
import tomllib
from collections.abc import Mapping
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
    raster_cells_per_m: float = 0.0  # cells per metre at which the world is rasterized; 0 = exact geometry

    def check(self) -> None:
        _require(1 <= self.beams <= 100_000, "beams", self.beams, "must be within [1, 100000]")
        _require(0 < self.fov_deg <= 360, "fov_deg", self.fov_deg, "must be within (0, 360]")
        _require(0 < self.max_range < math.inf, "max_range", self.max_range, "must be a finite number > 0")
        _require(0 <= self.range_min < self.max_range, "range_min", self.range_min, "must be within [0, max_range)")
        _require(0 <= self.noise_std < math.inf, "noise_std", self.noise_std, "must be a finite number >= 0")
        _require(0 <= self.dropout <= 1, "dropout", self.dropout, "must be within [0, 1]")
        _require(
            0 <= self.raster_cells_per_m <= 10_000, "raster_cells_per_m", self.raster_cells_per_m, "must be within [0, 10000]"
        )


@dataclass
class SimConfig:
    """The simulated run: a world, a path through it, a robot."""

    world: str = "room"  # room | corridor | office (see `lidarslam simulate --help`)
    speed: float = 0.5  # robot speed along the path, m/s
    rate: float = 10.0  # scans per second
    heading: str = "fixed"  # fixed (holonomic robot, the study's setting) | follow (turns along the path)
    turn_rate_deg: float = 90.0  # turning speed at corners when heading = follow, deg/s
    laps: int = 1  # times the world's closed path is driven

    def check(self) -> None:
        _require(0 < self.speed < math.inf, "speed", self.speed, "must be a finite number > 0")
        _require(0 < self.rate <= 1000, "rate", self.rate, "must be within (0, 1000]")
        _require(0 < self.turn_rate_deg < math.inf, "turn_rate_deg", self.turn_rate_deg, "must be a finite number > 0")
        _require(1 <= self.laps <= 10_000, "laps", self.laps, "must be within [1, 10000]")
        _require(self.heading in ("fixed", "follow"), "heading", self.heading, "must be fixed or follow")


@dataclass
class PatternConfig:
    """The study's pattern match."""

    cells_per_m: float = 50.0  # cells per metre of the 0/1 matrices
    search_distance: float = 0.15  # farthest motion tried between two scans, metres (per axis)

    def check(self) -> None:
        _check_resolution("cells_per_m", self.cells_per_m)
        _check_search_distance("search_distance", self.search_distance)


@dataclass
class StudyIcpConfig:
    """The study's ICP (nearest-neighbour vectors, histogram, mean of the top bins)."""

    bins_per_m: float = 50.0  # histogram bins per metre (bin width = 1 / bins_per_m)
    top_bins: int = 5  # number of most frequent vectors averaged (the study: five)

    def check(self) -> None:
        _check_resolution("bins_per_m", self.bins_per_m)
        _require(1 <= self.top_bins <= 10_000, "top_bins", self.top_bins, "must be within [1, 10000]")


@dataclass
class MapConfig:
    """The occupancy grid written as map.pgm / map.yaml / map.png."""

    cell_m: float = 0.05  # metres per cell (the map.yaml's resolution, ROS map_server's convention)
    p_hit: float = 0.7  # probability a return stands for
    p_miss: float = 0.4  # probability a beam passing through a cell stands for
    p_clamp: float = 0.98  # cell probabilities are clamped to [1 - p_clamp, p_clamp]
    margin: float = 1.0  # free border around the mapped area, metres

    def check(self) -> None:
        # A cell below a millimetre or above a hundred metres is no map of a building.
        _require(0.001 <= self.cell_m <= 100, "cell_m", self.cell_m, "must be within [0.001, 100] metres")
        # The occupancy grid's own ranges (log-odds: a hit raises a cell, a miss lowers it).
        _require(0.5 < self.p_hit < 1, "p_hit", self.p_hit, "must be within (0.5, 1)")
        _require(0 < self.p_miss < 0.5, "p_miss", self.p_miss, "must be within (0, 0.5)")
        _require(0.5 < self.p_clamp < 1, "p_clamp", self.p_clamp, "must be within (0.5, 1)")
        _require(0 <= self.margin <= 1000, "margin", self.margin, "must be within [0, 1000] metres")


@dataclass
class RunConfig:
    """`lidarslam run` / `demo`."""

    matcher: str = "slam"  # slam (full SLAM) | pattern | study-icp (the study's scan-to-scan matchers)
    max_dt: float = 0.02  # seconds: poses further apart than this in time are not associated

    def check(self) -> None:
        from lidarslam.pipeline import MATCHERS

        _require(self.matcher in MATCHERS, "matcher", self.matcher, f"must be one of {', '.join(MATCHERS)}")
        _require(self.max_dt >= 0, "max_dt", self.max_dt, "must be >= 0 (inf: no limit)")


@dataclass
class DemoConfig:
    """`lidarslam demo`: a simulated world where the robot turns and closes loops."""

    world: str = "office"  # the simulated world of the demo
    heading: str = "follow"  # the robot turns along its path (the full SLAM estimates rotation)
    laps: int = 1  # times the path is driven (its rooms and ring corridor already close loops)

    def check(self) -> None:
        _check_world(self.world)
        _require(self.heading in ("fixed", "follow"), "heading", self.heading, "must be fixed or follow")
        _require(1 <= self.laps <= 10_000, "laps", self.laps, "must be within [1, 10000]")


@dataclass
class SweepConfig:
    """The study's experiment: precision and runtime against resolution."""

    world: str = "room"  # the simulated world of the experiment (the study's room)
    cells_per_m: list[float] = field(default_factory=lambda: [50.0 * k for k in range(1, 11)])  # the resolutions compared, cells per metre
    algorithms: list[str] = field(default_factory=lambda: ["pattern", "study-icp"])  # matchers compared
    rasterize_world: bool = True  # the simulated lidar sees the world rasterized at each resolution, as in the study
    beams: int = 3600  # lidar beams in the experiment (dense: 0.1 degree steps)
    noise_std: float = 0.0  # range noise in the experiment, metres (the study: "the ideal environment")
    search_distance: float = 0.15  # the pattern match's search distance in the experiment, metres
    window_cells: int = 0  # if > 0, the search window is this many cells at every resolution instead
    lost_threshold: float = 1.0  # metres: a run whose position error ever exceeds this has lost track

    def check(self) -> None:
        from lidarslam.pipeline import STUDY_MATCHERS

        _check_world(self.world)
        _require(len(self.cells_per_m) > 0, "cells_per_m", self.cells_per_m, "must name at least one resolution")
        for v in self.cells_per_m:
            _check_resolution("cells_per_m", v)
        _require(len(self.algorithms) > 0, "algorithms", self.algorithms, "must name at least one algorithm")
        for a in self.algorithms:
            _require(a in STUDY_MATCHERS, "algorithms", a, f"must be one of {', '.join(STUDY_MATCHERS)}")
        _require(1 <= self.beams <= 100_000, "beams", self.beams, "must be within [1, 100000]")
        _require(0 <= self.noise_std < math.inf, "noise_std", self.noise_std, "must be a finite number >= 0")
        _check_search_distance("search_distance", self.search_distance)
        _require(0 <= self.window_cells <= 10_000, "window_cells", self.window_cells, "must be within [0, 10000]")
        _require(0 < self.lost_threshold, "lost_threshold", self.lost_threshold, "must be > 0 (inf: never lost)")


@dataclass
class Config:
    lidar: LidarConfig = field(default_factory=LidarConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    pattern: PatternConfig = field(default_factory=PatternConfig)
    study_icp: StudyIcpConfig = field(default_factory=StudyIcpConfig)
    # The [slam] table's overrides (nested dicts, the TOML's keys); see `slam_settings`.
    slam: dict[str, Any] = field(default_factory=dict)
    map: MapConfig = field(default_factory=MapConfig)
    run: RunConfig = field(default_factory=RunConfig)
    demo: DemoConfig = field(default_factory=DemoConfig)
    sweep: SweepConfig = field(default_factory=SweepConfig)


class _CheckError(ValueError):
    """A Python-owned option out of its range: (key, message)."""


def _require(ok: bool, key: str, value: Any, reason: str) -> None:
    if not ok:
        raise _CheckError(key, f"{key} = {value!r}: {reason}")


def _check_resolution(key: str, v: float) -> None:
    # The study's matchers rasterize each scan at this many cells per metre: beyond
    # 10000 (0.1 mm cells) the grids of a 10 m scan outgrow memory.
    _require(0 < v <= 10_000, key, v, "must be within (0, 10000] per metre")


def _check_search_distance(key: str, v: float) -> None:
    # Searched exhaustively in both axes: at most 10 m each way.
    _require(0 <= v <= 10, key, v, "must be within [0, 10] metres")


def _check_world(name: str) -> None:
    from lidarslam.sim.world import WORLDS

    _require(name in WORLDS, "world", name, f"must be one of {', '.join(WORLDS)}")


def _merge(base: dict[str, Any], changes: dict[str, Any]) -> dict[str, Any]:
    """``base`` with the nested tables of ``changes`` merged in (a copy)."""
    out = copy.deepcopy(base)
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def check_section(name: str, section: Any) -> None:
    """Runs a Python section's check (after a change in code, e.g. a CLI option):
    raises ValueError naming the section and key."""
    check = getattr(section, "check", None)
    if check is not None:
        try:
            check()
        except _CheckError as e:
            raise ValueError(f"[{name}] {e.args[1]}") from None


def slam_settings(config: Config) -> dict[str, Any]:
    """The effective [slam] options (every public key, the defaults filled in, as nested
    dicts) from the core, which checks them: raises ``_core.InputError`` naming the key."""
    from lidarslam import _core

    return _core.slam_options(config.slam)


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
        if section == "slam":
            config.slam = _merge(config.slam, values)
            from lidarslam import _core

            try:
                slam_settings(config)
            except _core.InputError as e:
                message = str(e)
                if message.startswith("[slam] ") and "unknown key" in message:
                    message += "; the flat [slam] keys of earlier versions moved to nested tables (see `lidarslam config`)"
                raise InputError(message, source) from None
            continue
        current = getattr(config, section)
        known = {f.name for f in dataclasses.fields(current)}
        changes = {}
        for key, value in values.items():
            if key not in known:
                close = difflib.get_close_matches(key, sorted(known), n=1)
                hint = f", did you mean `{close[0]}`?" if close else ""
                raise InputError(f"unknown key `{key}` in [{section}]{hint} (known: {', '.join(sorted(known))})", source)
            try:
                changes[key] = _check_type(value, getattr(current, key))
            except TypeError as e:
                raise InputError(f"[{section}] {key}: {e}", source) from None
        updated = dataclasses.replace(current, **changes)
        try:
            check_section(section, updated)
        except ValueError as e:
            raise InputError(str(e), source) from None
        setattr(config, section, updated)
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


def as_config(config: Config | Mapping[str, Any] | str | os.PathLike[str] | None = None, **slam: Any) -> Config:
    """The configuration the Python API is given: ``None`` (the defaults), a
    :class:`Config`, the path of a TOML file, or a mapping of the file's tables
    (``{"slam": {...}, "map": {"cell_m": 0.1}}``); then ``slam``'s keywords override its
    ``[slam]`` table (``loop_closure={"enabled": False}``). Checked: a bad key or value
    is an :class:`InputError` naming it."""
    if config is None:
        cfg = Config()
    elif isinstance(config, Config):
        cfg = config
    elif isinstance(config, (str, os.PathLike)):
        cfg = load_config(config)
    elif isinstance(config, Mapping):
        cfg = apply_overrides(Config(), copy.deepcopy(dict(config)), "config")
    else:
        raise TypeError(f"config must be a Config, a TOML file's path or a mapping of its tables, not {type(config).__name__}")
    if slam:
        cfg = apply_overrides(cfg, {"slam": copy.deepcopy(slam)}, "options")
    else:  # checked now, not at the first scan
        from lidarslam import _core

        try:
            slam_settings(cfg)
        except _core.InputError as e:
            raise InputError(str(e)) from None
    return cfg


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
    """The configuration as TOML, every key with its documentation: the [slam] tables
    from the core's definitions, then the Python sections, one comment per key."""
    from lidarslam import _core

    parts = ["# lidarslam configuration: every option, with its default (the constants that are no options are in the code).", ""]
    parts.append(_core.slam_config_toml(config.slam))
    for f in dataclasses.fields(config):
        if f.name == "slam":
            continue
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
