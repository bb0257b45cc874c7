"""Reliability on bad input (issue 19): each case that once ended in a silently wrong
result (exit 0), a traceback or an unclear message now ends in one clear line and exit
status 2, or in a counted and reported skip. Through the command line, in process."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from lidarslam.cli import main
from lidarslam.config import Config
from lidarslam.io import read_tum, write_carmen
from lidarslam.sim import simulate

import tiny_bags


@pytest.fixture(scope="module")
def scans():
    cfg = Config()
    cfg.sim.laps = 1
    return simulate(cfg, seed=2).scans[:120]


def run_cli(capsys, *args: str) -> tuple[int, str, str]:
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def one_line_error(code: int, err: str, *words: str) -> None:
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("lidarslam: error: "), err
    for w in words:
        assert w in lines[0], (w, err)


def log_with(tmp_path, scans, name="in.log", edit=None, header=None):
    """The scans as a CARMEN log, each FLASER line passed through ``edit`` and the
    lidarslam header line through ``header``."""
    path = tmp_path / name
    write_carmen(path, scans)
    lines = path.read_text().splitlines()
    out = []
    for line in lines:
        if line.startswith("FLASER") and edit is not None:
            line = edit(line)
        elif line.startswith("# lidarslam FLASER") and header is not None:
            line = header(line)
        out.append(line)
    path.write_text("\n".join(out) + "\n")
    return path


def ranges_to(value):
    def edit(line):
        f = line.split()
        n = int(f[1])
        f[2 : 2 + n] = [value] * n
        return " ".join(f)

    return edit


def header_key(key, value):
    def edit(line):
        items = [i if not i.startswith(key + "=") else f"{key}={value}" for i in line.split()]
        return " ".join(items)

    return edit


def no_beams(line):
    f = line.split()
    n = int(f[1])
    return " ".join(["FLASER", "0", *f[2 + n :]])


@pytest.mark.parametrize(
    "edit, header",
    [
        (ranges_to("nan"), None),
        (ranges_to("0"), None),
        (ranges_to("12.0"), None),  # every reading at range_max: no return
        (no_beams, None),
        (None, header_key("range_max", "-1")),
    ],
    ids=["nan", "zero", "max-range", "no-beams", "negative-range-max"],
)
def test_a_log_whose_every_scan_is_empty_is_an_error(tmp_path, capsys, scans, edit, header):
    log = log_with(tmp_path, scans, edit=edit, header=header)
    code, _, err = run_cli(capsys, "run", str(log), "--out", str(tmp_path / "out"))
    one_line_error(code, err, str(log), "none of the 120 scans has a return")
    assert not (tmp_path / "out").exists()


def test_a_log_with_many_empty_scans_warns(tmp_path, capsys, scans):
    k = iter(range(10**6))
    log = log_with(tmp_path, scans, edit=lambda line: ranges_to("nan")(line) if next(k) % 4 == 0 else line)
    code, _, err = run_cli(capsys, "run", str(log), "--out", str(tmp_path / "out"), "--matcher", "pattern")
    assert code == 0, err
    assert "warning: 30 of 120 scans (25%) have no return" in err, err


@pytest.mark.parametrize("value", ["0", "nan"])
def test_a_carmen_header_without_beam_directions_is_an_error(tmp_path, capsys, scans, value):
    log = log_with(tmp_path, scans, header=header_key("angle_increment", value))
    code, _, err = run_cli(capsys, "run", str(log), "--out", str(tmp_path / "out"))
    one_line_error(code, err, f"{log}:3:", "angle")


def test_a_rawlaser_without_beam_directions_is_an_error(tmp_path, capsys):
    log = tmp_path / "raw.log"
    # start angle, fov, resolution 0 with one beam is fine; 0 resolution with a fov is derived;
    # a resolution of 0 with 3 beams and no fov cannot be meant.
    log.write_text("RAWLASER1 0 -1.5 0.0 0.0 30.0 0.01 0 3 1.0 2.0 3.0 0 50.5 host 50.6\n")
    code, _, err = run_cli(capsys, "run", str(log), "--out", str(tmp_path / "out"))
    one_line_error(code, err, f"{log}:1:", "angular resolution")


def test_a_bag_without_beam_directions_is_an_error(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(tiny_bags, "SCANS", [{**s, "inc": 0.0} for s in tiny_bags.SCANS])
    bag = tiny_bags.write_ros1(tmp_path / "inc0.bag")
    code, _, err = run_cli(capsys, "run", str(bag), "--out", str(tmp_path / "out"))
    one_line_error(code, err, str(bag), "/scan: message 1 has", "angle_increment 0.0")


def test_a_bag_with_two_scan_topics_names_the_option(tmp_path, capsys):
    bag = tiny_bags.write_ros1(tmp_path / "two.bag", extra_scan_topic="/scan_rear")
    code, _, err = run_cli(capsys, "run", str(bag), "--out", str(tmp_path / "out"))
    one_line_error(code, err, "--topic")


def test_equal_stamps_are_renumbered_and_said_so(tmp_path, capsys, scans):
    def zero(line):
        f = line.split()
        f[-3] = f[-1] = "0.000000"
        return " ".join(f)

    log = log_with(tmp_path, scans, edit=zero)
    code, _, err = run_cli(capsys, "run", str(log), "--out", str(tmp_path / "out"), "--matcher", "pattern")
    assert code == 0, err
    assert "warning: the log's 120 scans have only 1 distinct stamps" in err, err
    text = (tmp_path / "out" / "trajectory.tum").read_text().splitlines()
    assert text[2].startswith("# stamps: the log's 120 scans have only 1 distinct stamps")
    t = read_tum(tmp_path / "out" / "trajectory.tum").timestamps
    assert np.array_equal(t, np.arange(120.0))


def test_stamps_that_go_backwards_are_said_so_and_listed_in_time_order(tmp_path, capsys, scans):
    k = itertools.count()

    def back(line):
        if next(k) != 50:
            return line
        f = line.split()
        f[-3] = f[-1] = f"{float(f[-1]) - 0.15:.6f}"  # between the two scans before it
        return " ".join(f)

    log = log_with(tmp_path, scans, edit=back)
    code, _, err = run_cli(capsys, "run", str(log), "--out", str(tmp_path / "out"), "--matcher", "pattern")
    assert code == 0, err
    assert "warning: 1 scan is stamped earlier than the scan before: the scans were tracked in the order read" in err, err
    t = read_tum(tmp_path / "out" / "trajectory.tum").timestamps
    assert len(t) == 120 and np.all(np.diff(t) > 0)


def test_eval_refuses_to_match_poses_that_share_a_stamp(tmp_path, capsys):
    def tum(path, stamps):
        path.write_text("".join(f"{t} {i} 0 0 0 0 0 1\n" for i, t in enumerate(stamps)))
        return path

    est = tum(tmp_path / "est.tum", [0.0, 1.0, 2.0])
    gt = tum(tmp_path / "gt.tum", [0.0, 0.0, 0.0])
    code, _, err = run_cli(capsys, "eval", str(est), "--ground-truth", str(gt))
    one_line_error(code, err, "ambiguous", "ground-truth")
    code, _, err = run_cli(capsys, "eval", str(gt), "--ground-truth", str(est))
    one_line_error(code, err, "ambiguous", "3 matched estimated poses")
    rel = tmp_path / "r.relations"
    rel.write_text("0.0 0.0 0 0 0 0 0 0\n")
    code, _, err = run_cli(capsys, "eval", str(gt), "--relations", str(rel))
    one_line_error(code, err, "ambiguous")


def test_unreadable_lines_are_counted_or_refused(tmp_path, capsys, scans):
    k = iter(range(10**6))
    log = log_with(tmp_path, scans, edit=lambda line: "\0\0" + line if next(k) in (5, 9) else line)
    with open(log, "a") as f:
        f.write("}}garbage line\n")
    code, _, err = run_cli(capsys, "run", str(log), "--out", str(tmp_path / "out"), "--matcher", "pattern")
    assert code == 0, err
    assert f"warning: skipped 3 unreadable lines (first: {log}:" in err, err
    import json

    assert json.loads((tmp_path / "out" / "metrics.json").read_text())["skipped_lines"] == 3
    assert json.loads((tmp_path / "out" / "metrics.json").read_text())["scans"] == 118
    code, _, err = run_cli(capsys, "run", str(log), "--out", str(tmp_path / "strict"), "--strict")
    one_line_error(code, err, f"{log}:", "NUL")


def test_topic_is_refused_for_a_carmen_log(tmp_path, capsys, scans):
    log = log_with(tmp_path, scans)
    code, _, err = run_cli(capsys, "run", str(log), "--topic", "/scan", "--out", str(tmp_path / "out"))
    one_line_error(code, err, "--topic applies to bags only")


@pytest.mark.parametrize(
    "args, words",
    [
        (["optimize", "x.g2o", "--iterations", "abc"], ["--iterations", "optimize --help"]),
        (["optimize", "x.g2o", "--iterations", "-5"], ["--iterations"]),
        (["run"], ["Missing argument"]),
        (["run", "missing.log", "--nope"], ["--nope"]),
        (["frobnicate"], ["frobnicate"]),
        (["eval", "t.tum", "--relations", "r", "--max-dt", "-1"], ["--max-dt"]),
        (["eval", "t.tum", "--relations", "r", "--max-dt", "nan"], ["--max-dt"]),
        (["simulate", "--seed", "-1"], ["--seed"]),
        (["demo", "--seed", "-1"], ["--seed"]),
        (["sweep", "--seed", "-1"], ["--seed"]),
        (["run", "missing.log"], ["missing.log", "no such file"]),
    ],
)
def test_usage_errors_are_one_line(tmp_path, capsys, monkeypatch, args, words):
    monkeypatch.chdir(tmp_path)
    code, _, err = run_cli(capsys, *args)
    one_line_error(code, err, *words)
    assert not any(tmp_path.iterdir())  # nothing was started


def test_eval_max_dt_zero_matches_equal_stamps(tmp_path, capsys):
    t = tmp_path / "t.tum"
    t.write_text("0 0 0 0 0 0 0 1\n1 1 0 0 0 0 0 1\n")
    code, out, err = run_cli(capsys, "eval", str(t), "--ground-truth", str(t), "--max-dt", "0", "--json")
    assert code == 0, err
    assert '"matched": 2' in out


G2O = "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\n"


@pytest.mark.parametrize(
    "text, words",
    [
        ("", ["no 2D pose graph"]),
        ("# only\n# comments\n", ["no 2D pose graph"]),
        ("VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\n", ["3D"]),
        ("FOO 1 2\nBAR 3\n", ["no 2D pose graph"]),
        (G2O + "EDGE_SE2 1 1 0 0 0 1 0 0 1 0 1\n", ["line 4", "self"]),
    ],
    ids=["empty", "comments", "3d", "unknown-tags-only", "self-loop"],
)
def test_optimize_refuses_a_file_without_a_2d_graph(tmp_path, capsys, text, words):
    g = tmp_path / "g.g2o"
    g.write_text(text)
    code, _, err = run_cli(capsys, "optimize", str(g))
    one_line_error(code, err, str(g), *words)


def test_optimize_counts_unknown_lines_or_refuses_them(tmp_path, capsys):
    g = tmp_path / "g.g2o"
    g.write_text(G2O + "FOO 1 2\nBAR\n")
    code, out, err = run_cli(capsys, "optimize", str(g), "--json")
    assert code == 0, err
    assert '"skipped_lines": 2' in out and "warning" in err and "line 4: FOO" in err, (out, err)
    code, _, err = run_cli(capsys, "optimize", str(g), "--strict")
    one_line_error(code, err, str(g), "line 4", "FOO")


@pytest.mark.parametrize(
    "toml, words",
    [
        ("[slam.frontend]\nwindow_m = 1000\nwindow_deg = 180\n", ["[slam.frontend] window_m", "within [0, 20]"]),
        ("[slam.frontend]\nwindow_m = 20\nwindow_deg = 180\n", ["[slam.frontend]"]),
        ("[slam.frontend.submap]\ncell_m = 0.0001\n", ["cell_m"]),
        ("[lidar]\nbeams = 100000000\n", ["[lidar] beams"]),
        ("[sim]\nlaps = 100000000\n", ["[sim] laps"]),
        ("[study_icp]\ntop_bins = -1\n", ["[study_icp] top_bins"]),  # was an OverflowError, exit 1
        ("[map]\nmargin = 1e12\n", ["[map] margin"]),  # was refused only after the whole run
        ("[run]\nmax_dt = nan\n", ["[run] max_dt"]),  # was accepted
        ("[pattern]\nsearch_distance = 1e12\n", ["[pattern] search_distance"]),  # was refused by the core, no file named
    ],
    ids=["window", "window-product", "cell", "beams", "laps", "top-bins", "margin", "max-dt", "search-distance"],
)
def test_options_that_make_a_run_unbounded_are_refused_up_front(tmp_path, capsys, scans, toml, words):
    # These once allocated gigabytes (window 1000 m: 24 GB, killed) or never finished.
    c = tmp_path / "c.toml"
    c.write_text(toml)
    log = log_with(tmp_path, scans)
    cmd = ["simulate"] if toml.startswith(("[lidar]", "[sim]")) else ["run", str(log)]
    code, _, err = run_cli(capsys, *cmd, "--config", str(c), "--out", str(tmp_path / "out"))
    one_line_error(code, err, str(c), *words)
    assert not (tmp_path / "out").exists()


def test_every_default_passes_its_check():
    import dataclasses

    from lidarslam.config import check_section, slam_settings

    c = Config()
    for f in dataclasses.fields(c):
        if f.name != "slam":
            check_section(f.name, getattr(c, f.name))
    assert slam_settings(c)["frontend"]["window_m"] == 0.15


def test_sweep_without_matplotlib_fails_before_the_sweep(tmp_path, capsys, monkeypatch):
    import sys

    import lidarslam.sweep

    def no_sweep(*args, **kwargs):
        raise AssertionError("the sweep ran before the missing matplotlib was reported")

    monkeypatch.setitem(sys.modules, "matplotlib", None)  # `import matplotlib` raises ImportError
    monkeypatch.setattr(lidarslam.sweep, "run_sweep", no_sweep)
    code, _, err = run_cli(capsys, "sweep", "--out", str(tmp_path / "s"))
    one_line_error(code, err, "matplotlib is needed", "lidarslam[plot]")
    assert not (tmp_path / "s").exists()
