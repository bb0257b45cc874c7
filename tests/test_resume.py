"""Saving a SLAM system and resuming it with a new log: Slam.save_state / Slam.resume,
`lidarslam run --save-state` / `--resume`, and the state file's checks."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import sim_room

import lidarslam
from lidarslam import metrics
from lidarslam.config import Config
from lidarslam.io import read_tum, write_carmen, write_tum

SCANS = 300
HALF = 150


@pytest.fixture(scope="module")
def room() -> tuple[Config, list[lidarslam.Scan], lidarslam.Trajectory]:
    """The first 300 scans of the simulated room (`sim_room`)."""
    return sim_room.room(seed=5, scans=SCANS)


def closures_across(g2o: str, first_nodes: int) -> int:
    """Edges of a g2o text from a node of the first part to one of the second, not neighbours."""
    count = 0
    for line in g2o.splitlines():
        if line.startswith("EDGE_SE2"):
            a, b = (int(v) for v in line.split()[1:3])
            count += a < first_nodes <= b and b > a + 1
    return count


def test_a_resumed_system_extends_the_saved_map(room, tmp_path) -> None:
    cfg, scans, gt = room
    first = lidarslam.Slam(cfg)
    for s in scans[:HALF]:
        first.add(s)
    first.finish()
    state = tmp_path / "first.state"
    first.save_state(state)
    resumed = lidarslam.Slam.resume(state, cfg)
    assert len(resumed) == HALF
    assert np.array_equal(resumed.trajectory().poses, first.trajectory().poses)
    assert resumed.map().shape == first.map().shape  # drawn from the saved nodes' returns
    for s in scans[HALF:]:
        resumed.add(s)
    resumed.finish()
    est = resumed.trajectory()
    assert len(resumed) == len(est) == SCANS
    assert closures_across(resumed.graph_g2o(), first.stats["nodes"]) > 0
    assert metrics.evaluate(est, gt)["ate_rmse"] < 0.02
    # The whole map: wider than the first half's.
    assert resumed.map().occupied.sum() > first.map().occupied.sum()
    # Saved again, and resumed again: the same system.
    again = tmp_path / "again.state"
    resumed.save_state(again)
    assert np.array_equal(lidarslam.Slam.resume(again, cfg).trajectory().poses, est.poses)


def test_a_resumed_map_keeps_its_options(room, tmp_path) -> None:
    cfg, scans, _ = room
    slam = lidarslam.Slam(cfg, loop_closure={"enabled": False})
    for s in scans[:30]:
        slam.add(s)
    state = tmp_path / "s.state"
    slam.save_state(state)
    assert lidarslam.Slam.resume(state)._core.options()["loop_closure"]["enabled"] is False
    # The saved options hold on the Python side too (its range filters), config or none.
    ranged = lidarslam.Slam(cfg, max_range_m=3.0, loop_closure={"enabled": False})
    for s in scans[:30]:
        ranged.add(s)
    ranged.save_state(tmp_path / "ranged.state")
    back = lidarslam.Slam.resume(tmp_path / "ranged.state")
    assert back.config.slam["max_range_m"] == 3.0 and back._max_range == 3.0
    assert len(lidarslam.Slam.resume(state, loop_closure={"enabled": False})) == 30  # agrees: fine
    with pytest.raises(lidarslam.InputError, match=r"s\.state: .*loop_closure\.enabled = True \(saved: False\)"):
        lidarslam.Slam.resume(state, loop_closure={"enabled": True})


def test_a_wrong_old_truncated_or_corrupt_state_is_an_input_error_naming_the_file(room, tmp_path) -> None:
    cfg, scans, _ = room
    slam = lidarslam.Slam(cfg)
    for s in scans[:30]:
        slam.add(s)
    with pytest.raises(lidarslam.InputError, match="finish"):  # searches running: saving would change the run
        slam.save_state(tmp_path / "early.state")
    assert not (tmp_path / "early.state").exists()
    slam.finish()
    good = tmp_path / "good.state"
    slam.save_state(good)
    data = good.read_bytes()
    cases = {
        "truncated.state": (data[: len(data) // 2], "truncated"),
        "zip.state": (b"PK\x03\x04" + bytes(100), "not a lidarslam state file"),
        "flipped.state": (data[:-9] + bytes([data[-9] ^ 4]) + data[-8:], "checksum"),
        "newer.state": (data[:16] + (99).to_bytes(4, "little") + data[20:], "format version 99"),
    }
    for name, (content, words) in cases.items():
        (tmp_path / name).write_bytes(content)
        with pytest.raises(lidarslam.InputError, match=words) as e:
            lidarslam.Slam.resume(tmp_path / name)
        assert str(e.value).startswith(str(tmp_path / name))
    with pytest.raises(lidarslam.InputError, match="no such file"):
        lidarslam.Slam.resume(tmp_path / "missing.state")
    with pytest.raises(lidarslam.InputError, match="is a directory"):
        lidarslam.Slam.resume(tmp_path)


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "lidarslam.cli", *args], capture_output=True, text=True, timeout=600)


def test_run_save_state_then_resume_on_the_command_line(room, tmp_path) -> None:
    _, scans, gt = room
    for name, part in (("first", scans[:HALF]), ("second", scans[HALF:])):
        (tmp_path / name).mkdir()
        write_carmen(tmp_path / name / "scans.log", part)
    write_tum(tmp_path / "second" / "ground_truth.tum", gt)  # the whole log's, for the resumed run
    state = tmp_path / "first.state"
    p = cli("run", str(tmp_path / "first"), "--out", str(tmp_path / "o1"), "--save-state", str(state))
    assert p.returncode == 0, p.stderr
    assert state.is_file() and f"--resume {state}" in p.stdout
    p = cli("run", str(tmp_path / "second"), "--out", str(tmp_path / "o2"), "--resume", str(state))
    assert p.returncode == 0, p.stderr
    trajectory = read_tum(tmp_path / "o2" / "trajectory.tum")
    assert len(trajectory) == SCANS
    m = json.loads((tmp_path / "o2" / "metrics.json").read_text())
    assert m["resumed"] == {"state": str(state), "scans": HALF} and m["ate_rmse"] < 0.02
    # A bad state: one line, status 2, and the output folder of the earlier run kept.
    junk = tmp_path / "junk.state"
    junk.write_bytes(b"not a state")
    p = cli("run", str(tmp_path / "second"), "--out", str(tmp_path / "o2"), "--resume", str(junk))
    assert p.returncode == 2 and p.stderr.strip().splitlines() == [
        f"lidarslam: error: {junk}: not a lidarslam state file (it does not start with its tag)"
    ], p.stderr
    assert len(read_tum(tmp_path / "o2" / "trajectory.tum")) == SCANS
    p = cli("run", str(tmp_path / "second"), "--out", str(tmp_path / "o3"), "--resume", str(state), "--matcher", "pattern")
    assert p.returncode == 2 and "slam matcher only" in p.stderr, p.stderr
    # A place the state cannot go is refused before any work.
    p = cli("run", str(tmp_path / "second"), "--out", str(tmp_path / "o4"), "--save-state", str(tmp_path))
    assert p.returncode == 2 and "--save-state: is a directory" in p.stderr and not (tmp_path / "o4").exists(), p.stderr
