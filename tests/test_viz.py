"""The live view: `lidarslam run --viz-save FILE.rrd` records what rerun shows, and
`--viz` without rerun-sdk is one line and status 2."""

from __future__ import annotations

import re
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest
import sim_room

from lidarslam.io import write_carmen

SCANS = 300


@pytest.fixture(scope="module")
def log(tmp_path_factory) -> Path:
    """The first 300 scans of the simulated room (`sim_room`) as a CARMEN log: loops close."""
    folder = tmp_path_factory.mktemp("log")
    write_carmen(folder / "scans.log", sim_room.room(seed=2, scans=SCANS)[1])
    return folder


def cli(*args: str, block_rerun: bool = False) -> subprocess.CompletedProcess:
    prelude = "import sys; sys.modules['rerun'] = None; " if block_rerun else ""
    code = prelude + f"sys.argv = ['lidarslam', *{list(args)!r}]; from lidarslam._entry import entry; entry()"
    if not block_rerun:
        code = "import sys; " + code
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)


def entity_rows(rrd: Path) -> Counter:
    """Rows logged per entity path, from `rerun rrd print` (the recording as rerun reads it)."""
    p = subprocess.run(
        [sys.executable, "-m", "rerun", "rrd", "print", str(rrd)],
        capture_output=True, text=True, timeout=120, env={"RERUN_ANALYTICS": "false", "PATH": "/usr/bin:/bin"},
    )
    assert p.returncode == 0, p.stderr
    rows: Counter = Counter()
    for m in re.finditer(r"with (\d+) rows? \([^)]*\) - (/\S+) -", p.stdout):
        rows[m.group(2)] += int(m.group(1))
    assert rows, p.stdout[-2000:]
    return rows


def test_the_recording_holds_scans_robot_trajectory_submaps_closures_and_map(log, tmp_path) -> None:
    pytest.importorskip("rerun")
    rrd = tmp_path / "run.rrd"
    p = cli("run", str(log), "--out", str(tmp_path / "out"), "--viz-save", str(rrd))
    assert p.returncode == 0, p.stderr
    rows = entity_rows(rrd)
    assert rows["/world/scan"] == SCANS and rows["/world/robot"] == SCANS, rows
    assert rows["/world/trajectory"] >= SCANS // 25, rows
    submaps = [e for e in rows if e.startswith("/world/submaps/")]
    assert len(submaps) >= 3 and "/world/submaps/0" in submaps, rows
    assert rows["/world/loop_closures"] >= 1 and rows["/world/map"] == 1, rows


def test_viz_without_rerun_is_one_line_and_status_2(log, tmp_path) -> None:
    p = cli("run", str(log), "--out", str(tmp_path / "out"), "--viz", block_rerun=True)
    assert p.returncode == 2, p.stderr
    assert p.stderr.strip().splitlines() == [
        "lidarslam: error: --viz needs the rerun-sdk package: pip install 'lidarslam[viz]'"
    ], p.stderr
    assert not (tmp_path / "out").exists()  # nothing written
    p = cli("run", str(log), "--out", str(tmp_path / "out"), "--viz-save", str(tmp_path / "x.txt"), block_rerun=True)
    assert p.returncode == 2 and "must name an .rrd file" in p.stderr, p.stderr
