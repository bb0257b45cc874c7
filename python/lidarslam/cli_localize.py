"""`lidarslam localize`: a log localized on a saved map (see `localization.py`).

Registered by `cli.py` (`command()(localize)`), on the app of whichever copy of that
module runs: `python -m lidarslam.cli` runs it as `__main__`."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Annotated, Optional

import typer

from lidarslam.cli_options import ConfigOpt
from lidarslam.config import load_config
from lidarslam.errors import InputError


def localize(
    input: Annotated[Path, typer.Argument(help="A ROS1/ROS2 bag, a CARMEN log or a `simulate` folder.")],
    map_yaml: Annotated[Path, typer.Option("--map", help="The map to localize on: a map_server YAML (ours or any).")],
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("lidarslam-localize"),
    initial_pose: Annotated[
        Optional[str],
        typer.Option(help="The robot's pose on the map at the first scan, x,y,yaw (default: searched for over the whole map)."),
    ] = None,
    topic: Annotated[Optional[str], typer.Option(help="LaserScan topic of a bag (default: the only one).")] = None,
    laser_offset: Annotated[Optional[str], typer.Option(help="Laser pose on the robot, x,y,yaw (default: the bag's tf_static, else 0,0,0).")] = None,
    config: ConfigOpt = None,
) -> None:
    """Localize a log on a saved map: writes trajectory.tum (poses on the map), map.pgm/.yaml/.png and metrics.json into OUT."""
    from lidarslam.cli import _note, _progress, _summary, out_console  # loaded by now: it registers this
    from lidarslam.cli_input import parse_offset
    from lidarslam.localization import localize as run_localize

    cfg = load_config(config)
    if not map_yaml.exists():
        raise InputError("no such file", map_yaml)
    pose = parse_offset(initial_pose, "--initial-pose")
    offset = parse_offset(laser_offset)
    tasks: dict[str, int] = {}
    with _progress() as progress, warnings.catch_warnings():
        warnings.showwarning = lambda message, *_args, **_kw: _note(str(message))  # the reader's notes, as `run` prints them

        def update(k: int, n: int) -> None:
            if "localize" not in tasks:
                tasks["localize"] = progress.add_task("localize", total=n)
            progress.update(tasks["localize"], completed=k)

        result = run_localize(
            input, map_yaml, cfg, out=out, initial_pose=pose, topic=topic, laser_offset=offset, progress=update, out_option="--out"
        )
    m = result.metrics
    s = m["localization"]
    _summary(
        f"lidarslam localize: {m['input']}",
        [
            ("scans localized", f"{m['localized_scans']} of {m['scans']}", ""),
            ("found by the global search", s["found"], "times"),
            ("lost", s["lost"], "times"),
            ("time per scan, median", m["ms_per_scan_median"], "ms"),
            *([("ATE RMSE", m["ate_rmse"], "m")] if "ate_rmse" in m else []),
        ],
    )
    for w in m["warnings"]:
        _note(f"warning: {w}")
    out_console.print(f"wrote {out}/: trajectory.tum, map.yaml, map.pgm, map.png, metrics.json", highlight=False, markup=False)
