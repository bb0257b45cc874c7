"""`lidarslam eval`'s work: which frame's poses to score, the alignment, the figures.

A run's trajectory holds the robot base's poses, starting at the origin (`run` applies
the laser offset and starts the map at the first scan). Some references are of the
laser's poses instead (Freiburg 079's relations: BENCHMARKS.md, "The frame of the
relations"), so ``--frame laser`` scores the laser's: the base poses composed with the
offset the run applied, which `run` records in metrics.json (``laser_offset``) beside
the trajectory, or ``--laser-offset``. A ground truth has its own start pose: the
alignment (``--align``) says how the two are laid over each other.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from lidarslam.cli_input import parse_offset
from lidarslam.errors import InputError

FRAMES = ("base", "laser")

# The ground-truth figures as `run` and `eval` print them: (label, `--json` key, unit).
GROUND_TRUTH_ROWS = [
    ("ATE RMSE", "ate_rmse", "m"),
    ("ΔE (study eq. 2)", "delta_e", "m"),
    ("RPE translation", "rpe_trans", "m"),
    ("RPE rotation", "rpe_rot", "deg"),
]

# What eval prints for relations: (label, `--json` key, unit).
RELATIONS_ROWS = [
    ("relations scored", "n", ""),
    ("relations unmatched", "unmatched", ""),
    ("translation error, mean", "trans_abs_mean", "m"),
    ("translation error, std", "trans_abs_std", "m"),
    ("squared translation error, mean", "trans_sq_mean", "m²"),
    ("squared translation error, std", "trans_sq_std", "m²"),
    ("rotation error, mean", "rot_abs_mean", "deg"),
    ("rotation error, std", "rot_abs_std", "deg"),
    ("squared rotation error, mean", "rot_sq_mean", "deg²"),
    ("squared rotation error, std", "rot_sq_std", "deg²"),
]


def recorded_laser_offset(traj: Path) -> tuple[float, float, float] | None:
    """The laser offset the run that wrote ``traj`` applied (metrics.json beside it),
    or None when there is no such record (not a run's folder, or an older run's)."""
    path = traj.parent / "metrics.json"
    if not path.is_file():
        return None
    try:
        value = json.loads(path.read_text()).get("laser_offset")
    except (OSError, ValueError, AttributeError) as e:
        raise InputError(f"cannot read the laser offset it records: {e}", path) from e
    if value is None:
        return None
    if not (isinstance(value, list) and len(value) == 3 and all(isinstance(v, (int, float)) for v in value)
            and all(math.isfinite(v) for v in value)):
        raise InputError(f"laser_offset must be three finite numbers [x, y, yaw], got {value!r}", path)
    return (float(value[0]), float(value[1]), float(value[2]))


def frame_offset(traj: Path, frame: str, laser_offset: str | None) -> tuple[float, float, float] | None:
    """The pose on the robot of the frame to score (None: the base, as written)."""
    if frame not in FRAMES:
        raise InputError(f"--frame must be one of {', '.join(FRAMES)}, got {frame!r}")
    given = parse_offset(laser_offset, "--laser-offset")
    if frame == "base":
        if given is not None:
            raise InputError("--laser-offset goes with --frame laser")
        return None
    if given is not None:
        return given
    recorded = recorded_laser_offset(traj)
    if recorded is None:
        raise InputError(
            f"--frame laser needs the laser's offset: give --laser-offset x,y,yaw, or evaluate a trajectory.tum "
            f"beside the metrics.json of the run that wrote it (none with a laser_offset in {traj.parent})"
        )
    return recorded


def evaluate_files(
    traj: Path,
    ground_truth: Path | None,
    relations: Path | None,
    *,
    max_dt: float | None,
    frame: str,
    laser_offset: str | None,
    align: str,
) -> tuple[dict[str, Any], list[tuple[str, str, str]]]:
    """The figures of ``traj`` against a ground truth or relations, and the rows to print."""
    from lidarslam import metrics
    from lidarslam.io import read_relations, read_tum

    if (ground_truth is None) == (relations is None):
        raise InputError("give exactly one of --ground-truth or --relations")
    if max_dt is not None and not max_dt >= 0:  # inf: no limit
        raise InputError(f"--max-dt must be a number of seconds >= 0 (inf: no limit), got {max_dt}")
    if align not in metrics.ALIGNMENTS:
        raise InputError(f"--align must be one of {', '.join(metrics.ALIGNMENTS)}, got {align!r}")
    if relations is not None and align != "first":
        raise InputError("--align applies to --ground-truth (relations compare relative poses: no alignment)")
    offset = frame_offset(traj, frame, laser_offset)
    est = read_tum(traj)
    if offset is not None:
        est = metrics.at_offset(est, offset)
    if ground_truth is not None:
        gt = read_tum(ground_truth)
        m = metrics.evaluate(est, gt, max_dt=max_dt if max_dt is not None else 0.02, align=align)
        rows = [*GROUND_TRUTH_ROWS, ("poses matched", "matched", "")]
    else:
        m = metrics.relations_error(est, read_relations(relations), max_dt=max_dt if max_dt is not None else 0.01)
        rows = list(RELATIONS_ROWS)
    m["frame"] = frame
    if offset is not None:
        m["laser_offset"] = list(offset)
    if ground_truth is not None:
        m["align"] = align
    return m, rows
