"""A live view of a run in rerun (https://rerun.io): ``lidarslam run --viz`` (a viewer
is started) or ``--viz-save FILE.rrd`` (a recording to open later with ``rerun
FILE.rrd``). Needs the ``rerun-sdk`` package (``pip install 'lidarslam[viz]'``).

What is logged, on the ``scan`` timeline (the scan's index) and the ``time`` one (its
stamp, seconds):

- ``world/scan``: each scan's returns where the SLAM puts them, as it is tracked;
- ``world/robot``: the robot's pose (an arrow along its heading);
- ``world/trajectory``: the estimate so far, corrected as closures arrive (every
  ``every`` scans, or a twentieth of the run so far if longer, and at the end);
- ``world/submaps/N``: each submap's fused returns once it is finished, at its anchor's
  pose then; all of them again at the end, at the final poses;
- ``world/loop_closures``: a segment between the two nodes of every closure in the graph;
- ``world/map``: the final map's occupied cells (static).
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Any

import numpy as np

from lidarslam.errors import InputError

SCAN_COLOR = (230, 120, 30)
TRAJECTORY_COLOR = (220, 40, 40)
SUBMAP_COLOR = (90, 90, 90)
CLOSURE_COLOR = (40, 160, 60)
MAP_COLOR = (20, 20, 20)


def require_rerun(option: str) -> Any:
    """The rerun module, or an InputError naming ``option`` if it is not installed."""
    try:
        import rerun
    except ImportError:
        raise InputError(f"{option} needs the rerun-sdk package: pip install 'lidarslam[viz]'") from None
    if not hasattr(rerun, "set_time"):
        raise InputError(f"{option} needs rerun-sdk 0.23 or later (found {getattr(rerun, '__version__', '?')})")
    return rerun


def _world(pose: np.ndarray, points: np.ndarray) -> np.ndarray:
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return points @ np.array([[c, s], [-s, c]]) + pose[:2]


class RerunView:
    """Logs a run to rerun (see the module documentation). ``save``: write the recording
    to this ``.rrd`` file; otherwise a viewer is spawned. ``every``: the fewest scans between two
    logs of the trajectory, the submaps finished and the closures."""

    def __init__(self, save: str | os.PathLike[str] | None = None, *, option: str = "--viz", every: int = 25) -> None:
        self.rr = require_rerun(option)
        self.recording = self.rr.RecordingStream("lidarslam")
        try:
            if save is not None:
                self.recording.save(os.fspath(save))
            else:
                self.recording.spawn()
        except (OSError, RuntimeError) as e:
            where = f"cannot write {save}" if save is not None else "cannot start a rerun viewer (--viz-save records instead)"
            raise InputError(f"{option}: {where}: {str(e).splitlines()[0] if str(e) else type(e).__name__}") from None
        self.every = max(1, int(every))
        self._next_graph = 0
        self._submaps_logged = 0

    def _set_time(self, k: int, stamp: float) -> None:
        self.recording.set_time("scan", sequence=k)
        self.recording.set_time("time", duration=float(stamp))

    def scan(self, k: int, stamp: float, pose: Any, points: np.ndarray, core: Any) -> None:
        """Scan ``k`` (``points`` in the base frame) tracked at ``pose``; ``core`` is the
        running ``_core.Slam``."""
        rr, rec = self.rr, self.recording
        pose = np.asarray(pose, dtype=np.float64)
        self._set_time(k, stamp)
        rec.log("world/scan", rr.Points2D(_world(pose, points), radii=0.02, colors=SCAN_COLOR))
        heading = 0.5 * np.array([np.cos(pose[2]), np.sin(pose[2])])
        rec.log("world/robot", rr.Arrows2D(origins=[pose[:2]], vectors=[heading], colors=TRAJECTORY_COLOR))
        if k >= self._next_graph:
            self._graph(core, final=False)
            # Every `every` scans, then at a twentieth of the run so far: the whole
            # trajectory is logged again each time (closures move all of it), so a
            # fixed rhythm would make the recording grow with the square of the scans.
            self._next_graph = k + max(self.every, k // 20)

    def _graph(self, core: Any, final: bool) -> None:
        rr, rec = self.rr, self.recording
        _, poses = core.trajectory()
        if len(poses):
            rec.log("world/trajectory", rr.LineStrips2D([np.asarray(poses)[:, :2]], colors=TRAJECTORY_COLOR, radii=0.03))
        count = core.submap_count()
        for s in range(0 if final else self._submaps_logged, count):
            anchor, points, finished = core.submap(s)
            if not finished and not final:
                break
            rec.log(f"world/submaps/{s}", rr.Points2D(_world(np.asarray(anchor), np.asarray(points)), radii=0.025, colors=SUBMAP_COLOR))
            if not final:
                self._submaps_logged = s + 1
        pairs = np.asarray(core.closures())
        if len(pairs):
            nodes = np.asarray(core.node_poses())[:, :2]
            rec.log("world/loop_closures", rr.LineStrips2D(np.stack([nodes[pairs[:, 0]], nodes[pairs[:, 1]]], axis=1), colors=CLOSURE_COLOR, radii=0.01))

    def finish(self, k: int, stamp: float, core: Any) -> None:
        """After the final optimization: the graph at its final poses."""
        self._set_time(k, stamp)
        self._graph(core, final=True)

    def map(self, occupied: np.ndarray) -> None:
        """The final map's occupied cells (world frame, (N, 2))."""
        self.recording.log("world/map", self.rr.Points2D(occupied, radii=0.025, colors=MAP_COLOR), static=True)

    def close(self) -> None:
        self.recording.flush()
        disconnect = getattr(self.recording, "disconnect", None)
        if disconnect is not None:
            disconnect()


def open_view(viz: bool, viz_save: Path | None, stack: contextlib.ExitStack) -> RerunView | None:
    """The view of `run --viz` / `--viz-save FILE.rrd` (None without either), closed
    by ``stack``; a bad file name or no rerun-sdk is an InputError before any work."""
    if not viz and viz_save is None:
        return None
    if viz_save is not None and viz_save.suffix != ".rrd":
        raise InputError(f"--viz-save must name an .rrd file, got {viz_save}")
    view = RerunView(viz_save, option="--viz-save" if viz_save is not None else "--viz")
    stack.callback(view.close)
    return view
