"""Reliability of the output folder and of signals, through real child processes (issue
19): an interrupted or failed run leaves the previous complete set of files or the new
one, never a mix and no temporary file; SIGTERM and SIGHUP end a run like Ctrl-C;
output paths are checked before any work; a full disk (an injected file-size limit)
names the file."""

from __future__ import annotations

import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lidarslam.output_folder import RUN_FILES

RUN = [sys.executable, "-m", "lidarslam"]  # its __main__ is the console script's entry point


def default_signals() -> None:
    """In the child, before it runs: the signals' default actions, as from a terminal. A
    shell's background job (how CI may start the tests) inherits SIGINT as ignored, and
    an ignored signal rightly stays ignored in lidarslam."""
    for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(s, signal.SIG_DFL)


def cli(*args: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([*RUN, *args], capture_output=True, text=True, timeout=600, **kw)


@pytest.fixture(scope="module")
def sim(tmp_path_factory) -> Path:
    """A short simulated run (the robot at 2 m/s: about 230 scans, a few seconds of SLAM,
    still long enough to interrupt while tracking): these tests are about the output
    folder and signals, not accuracy."""
    folder = tmp_path_factory.mktemp("rel")
    (folder / "fast.toml").write_text("[sim]\nspeed = 2.0\n")
    out = folder / "sim"
    p = cli("simulate", "--out", str(out), "--seed", "3", "--config", str(folder / "fast.toml"))
    assert p.returncode == 0, p.stderr
    return out


@pytest.fixture()
def previous(sim, tmp_path) -> tuple[Path, dict[str, bytes]]:
    """A complete run (the study's pattern matcher: no graph.g2o) in tmp_path/out, and its files."""
    out = tmp_path / "out"
    p = cli("run", str(sim), "--matcher", "pattern", "--out", str(out))
    assert p.returncode == 0, p.stderr
    return out, {f.name: f.read_bytes() for f in out.iterdir()}


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def assert_old_or_new(out: Path, old: dict[str, bytes]) -> str:
    """The folder holds exactly the previous run's files, or a complete new set; which."""
    files = {f.name: f.read_bytes() for f in out.iterdir()}
    if files == old:
        return "old"
    assert set(files) == RUN_FILES, sorted(files)  # a complete slam run (with ground truth: a simulate folder)
    m = json.loads(files["metrics.json"])
    assert m["matcher"] == "slam" and m["scans"] == len(files["trajectory.tum"].splitlines()) - 1
    return "new"


def wait_for(cond, timeout: float = 120.0) -> None:
    t0 = time.monotonic()
    while not cond():
        assert time.monotonic() - t0 < timeout, "timed out"
        time.sleep(0.005)


def staging(out: Path) -> list[Path]:
    return [p for p in out.parent.glob(f".{out.name}.*.tmp") if p.is_dir()]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_a_run_interrupted_while_tracking_keeps_the_previous_outputs(sim, previous, sig):
    out, old = previous
    child = subprocess.Popen([*RUN, "run", str(sim), "--out", str(out)], stderr=subprocess.PIPE, text=True,
                             preexec_fn=default_signals)
    wait_for(lambda: staging(out))  # the run has checked its output and started
    time.sleep(0.5)  # tracking
    child.send_signal(sig)
    _, err = child.communicate(timeout=60)
    assert child.returncode == 128 + sig, err
    assert "Traceback" not in err and err.strip().startswith("lidarslam: interrupted"), err
    assert assert_old_or_new(out, old) == "old"
    assert leftovers(out.parent) == []


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_a_run_interrupted_while_writing_leaves_one_complete_set(sim, previous, sig):
    out, old = previous
    child = subprocess.Popen([*RUN, "run", str(sim), "--out", str(out)], stderr=subprocess.PIPE, text=True,
                             preexec_fn=default_signals)
    # The first file of the new set (in the hidden folder) or its temporary file.
    wait_for(lambda: any(any(s.iterdir()) for s in staging(out)) or child.poll() is not None)
    child.send_signal(sig)
    _, err = child.communicate(timeout=60)
    assert "Traceback" not in err, err
    which = assert_old_or_new(out, old)
    # Interrupted: either set (the signal may land after the swap); finished: the new one.
    assert child.returncode == 128 + sig or (child.returncode == 0 and which == "new"), (which, child.returncode, err)
    assert leftovers(out.parent) == []


def test_a_run_replaces_another_kind_of_run_whole(sim, tmp_path):
    out = tmp_path / "out"
    assert cli("run", str(sim), "--out", str(out)).returncode == 0  # slam, ground truth
    assert (out / "graph.g2o").exists() and (out / "ground_truth.tum").exists()
    log = sim / "scans.log"  # no ground truth beside a plain log
    p = cli("run", str(log), "--matcher", "pattern", "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert sorted(f.name for f in out.iterdir()) == sorted(RUN_FILES - {"graph.g2o", "ground_truth.tum"})


def _limit_file_size(limit: int):
    def apply() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG instead
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return apply


def test_a_failed_write_names_the_file_and_keeps_the_previous_outputs(sim, previous):
    # A file-size limit fails the first file that grows past it, as a full disk does.
    out, old = previous
    p = subprocess.run([*RUN, "run", str(sim), "--out", str(out)], capture_output=True, text=True, timeout=600,
                       preexec_fn=_limit_file_size(20_000))
    assert p.returncode == 2, p.stderr
    line = p.stderr.strip()
    assert "\n" not in line and "Traceback" not in line
    assert line.startswith(f"lidarslam: error: {out}/") and "File too large" in line and ".tmp" not in line, line
    assert assert_old_or_new(out, old) == "old"
    assert leftovers(out.parent) == []


def test_a_failed_write_into_a_new_folder_leaves_nothing(sim, tmp_path):
    out = tmp_path / "new"
    p = subprocess.run([*RUN, "run", str(sim), "--out", str(out)], capture_output=True, text=True, timeout=600,
                       preexec_fn=_limit_file_size(20_000))
    assert p.returncode == 2 and "File too large" in p.stderr, p.stderr
    assert not out.exists() and leftovers(tmp_path) == []


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda d: d / "file.txt", "exists and is not a folder"),
        (lambda d: d / "dangling", "symbolic link to nothing"),
        (lambda d: d / "foreign", "holds files that `run` does not write (notes.txt)"),
        (lambda d: Path(""), "must name a folder"),
    ],
)
def test_a_bad_output_folder_is_refused_before_any_work(sim, tmp_path, make, message):
    (tmp_path / "file.txt").write_text("x")
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    (tmp_path / "foreign").mkdir()
    (tmp_path / "foreign" / "notes.txt").write_text("mine")
    # The input does not exist: the output is checked first, before anything is read.
    p = cli("run", str(tmp_path / "missing.log"), "--out", str(make(tmp_path)), cwd=tmp_path)
    assert p.returncode == 2 and message in p.stderr, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    assert (tmp_path / "foreign" / "notes.txt").read_text() == "mine"
    assert sorted(os.listdir(tmp_path)) == ["dangling", "file.txt", "foreign"]


def test_optimize_checks_its_output_before_the_work(tmp_path):
    g = tmp_path / "g.g2o"
    g.write_text("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\n")
    (tmp_path / "dir").mkdir()
    p = cli("optimize", str(g), "--out", str(tmp_path / "dir"))
    assert p.returncode == 2 and "is a folder" in p.stderr, p.stderr
    p = cli("optimize", str(g), "--out", str(tmp_path / "no" / "such.g2o"))
    assert p.returncode == 2 and "does not exist" in p.stderr, p.stderr


def handles_sigterm(pid: int) -> bool:
    """The process has installed its SIGTERM handler (lidarslam._entry's first step)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("SigCgt:"):
            return bool(int(line.split()[1], 16) >> (signal.SIGTERM - 1) & 1)
    return False


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs Linux's /proc to see the handler installed")
@pytest.mark.parametrize("delay", [0.0, 0.05, 0.2, 0.4])
def test_ctrl_c_during_start_up_ends_in_one_line(sim, tmp_path, delay):
    # From the moment the entry point has taken over the signals (before the command
    # line's imports: typer, rich, numpy), not before: Python's own start-up is not ours.
    child = subprocess.Popen([*RUN, "run", str(sim), "--out", str(tmp_path / "o")], stderr=subprocess.PIPE, text=True,
                             preexec_fn=default_signals)
    wait_for(lambda: child.poll() is not None or handles_sigterm(child.pid))
    time.sleep(delay)
    child.send_signal(signal.SIGINT)
    _, err = child.communicate(timeout=60)
    assert "Traceback" not in err, err
    if child.returncode != 0:  # (a fast machine may have finished)
        assert child.returncode == 130 and err.strip().splitlines()[-1].startswith("lidarslam: interrupted"), err
