"""Progress without a terminal: plain lines on stdout (issue 20, item 4: the demo printed
nothing for 26 s when its output was not a terminal)."""

from __future__ import annotations

import io
import subprocess
import sys

from rich.console import Console

from lidarslam.cli_progress import LineProgress, progress


def test_a_line_at_the_first_step_then_at_most_every_period():
    out = io.StringIO()
    now = [100.0]
    p = LineProgress(Console(file=out, width=200), period=5.0, clock=lambda: now[0])
    with p:
        task = p.add_task("slam", total=200)
        for k in range(1, 201):
            now[0] += 0.125  # 8 scans a second: 25 s in all
            p.update(task, completed=k)
    lines = out.getvalue().splitlines()
    assert lines[0] == "lidarslam: slam: 1 of 200 scans (0%), 0 s", lines
    assert lines[1] == "lidarslam: slam: 41 of 200 scans (20%), 5 s", lines
    assert len(lines) == 5, lines  # at 0.125, 5.125, 10.125, 15.125 and 20.125 s


def test_a_terminal_gets_the_bar_and_a_pipe_the_lines():
    assert isinstance(progress(Console(file=io.StringIO()), Console(file=io.StringIO())), LineProgress)
    from rich.progress import Progress

    assert isinstance(progress(Console(file=io.StringIO(), force_terminal=True), Console()), Progress)


def test_a_run_without_a_terminal_says_how_far_it_is(tmp_path):
    sim = tmp_path / "sim"
    run = [sys.executable, "-m", "lidarslam.cli"]
    assert subprocess.run([*run, "simulate", "--out", str(sim), "--seed", "2"], capture_output=True, timeout=600).returncode == 0
    p = subprocess.run([*run, "run", str(sim / "scans.log"), "--matcher", "pattern", "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    first = p.stdout.splitlines()[0]
    assert first.startswith("lidarslam: pattern: 1 of ") and first.endswith(" s"), p.stdout
    assert "lidarslam: warning" not in p.stderr and "scans (" not in p.stderr, p.stderr
