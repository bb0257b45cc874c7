"""The command line end to end, through a subprocess: outputs, summaries, bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lidarslam.io import read_pgm_yaml, read_tum


def cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "lidarslam.cli", *args], capture_output=True, text=True, cwd=cwd, timeout=600
    )


@pytest.fixture(scope="module")
def simulated(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sim")
    p = cli("simulate", "--out", str(out), "--seed", "1")
    assert p.returncode == 0, p.stderr
    assert (out / "scans.log").exists() and (out / "ground_truth.tum").exists()
    return out


def test_help_on_every_command():
    for cmd in ("simulate", "run", "eval", "sweep", "demo", "optimize", "config"):
        p = cli(cmd, "--help")
        assert p.returncode == 0, (cmd, p.stderr)
        assert "Usage" in p.stdout


def test_version_is_printed_and_help_still_lists_the_commands():
    from lidarslam import __version__

    p = cli("--version")
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == f"lidarslam {__version__}"
    p = cli("--help")
    assert p.returncode == 0 and "--version" in p.stdout and "simulate" in p.stdout, p.stdout
    # No arguments: the help, as before.
    assert "Usage" in cli().stdout + cli().stderr


def test_eval_of_relations_prints_words_and_json_prints_keys(tmp_path):
    est = tmp_path / "est.tum"
    est.write_text("".join(f"{t} {0.5 * t} 0 0 0 0 0 1\n" for t in range(5)))
    rel = tmp_path / "r.relations"
    rel.write_text("0.0 1.0 0.5 0 0 0 0 0\n1.0 3.0 1.1 0 0 0 0 0\n")
    p = cli("eval", str(est), "--relations", str(rel))
    assert p.returncode == 0, p.stderr
    assert "translation error, mean" in p.stdout and "trans_abs_mean" not in p.stdout, p.stdout
    e = json.loads(cli("eval", str(est), "--relations", str(rel), "--json").stdout)
    assert e["n"] == 2 and e["trans_abs_mean"] == pytest.approx(0.05)


def test_simulate_writes_a_log_that_reads_back(simulated):
    from lidarslam.io import read_carmen

    scans = list(read_carmen(simulated / "scans.log"))
    gt = read_tum(simulated / "ground_truth.tum")
    assert len(scans) == len(gt) > 500
    assert len(scans[0].ranges) == 1440
    assert abs(scans[0].angle_min + np.pi) < 1e-12


def test_run_then_eval(simulated, tmp_path):
    out = tmp_path / "run"
    p = cli("run", str(simulated), "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert "ATE RMSE" in p.stdout
    for f in ("trajectory.tum", "ground_truth.tum", "map.pgm", "map.yaml", "map.png", "metrics.json"):
        assert (out / f).exists(), f
    assert f"wrote {out}/: trajectory.tum, ground_truth.tum, map.yaml, map.pgm, map.png, graph.g2o, metrics.json" in p.stdout
    m = json.loads((out / "metrics.json").read_text())
    assert m["scans"] == len(read_tum(simulated / "ground_truth.tum"))
    assert m["ate_rmse"] < 0.6
    q = m["ms_per_scan_quarters"]  # the mean over the quarters is the mean without the final optimization
    assert len(q) == 4 and all(v > 0 for v in q) and m["finish_seconds"] >= 0
    assert 0 < m["peak_memory_mb_before_map"] <= m["peak_memory_mb"]
    n = m["scans"] - 1
    sizes = [len(c) for c in np.array_split(np.zeros(n), 4)]
    assert np.dot(q, sizes) / n == pytest.approx(m["ms_per_scan_mean"] - 1000 * m["finish_seconds"] / n, rel=1e-9, abs=1e-9)
    probs, res, origin = read_pgm_yaml(out / "map.yaml")
    assert res == 0.05 and np.nanmax(probs) > 0.9
    table = cli("eval", str(out / "trajectory.tum"), "--ground-truth", str(simulated / "ground_truth.tum"))
    assert table.returncode == 0 and "ATE RMSE" in table.stdout and "ate_rmse" not in table.stdout, table.stdout
    p = cli("eval", str(out / "trajectory.tum"), "--ground-truth", str(simulated / "ground_truth.tum"), "--json")
    assert p.returncode == 0, p.stderr
    e = json.loads(p.stdout)
    assert set(e) >= {"ate_rmse", "delta_e", "rpe_trans", "rpe_rot"}
    assert abs(e["ate_rmse"] - m["ate_rmse"]) < 1e-6
    # What the files say of their frame, and which scan each node of the graph is.
    assert m["laser_offset"] == [0.0, 0.0, 0.0]
    header = (out / "trajectory.tum").read_text().splitlines()[1]
    assert header.startswith("# frame: the robot base's poses") and "first scan's pose" in header, header
    assert (out / "ground_truth.tum").read_text().splitlines()[1].startswith("# frame: the ground truth's own")
    from lidarslam.io.g2o import read_node_stamps

    stamps = read_node_stamps(out / "graph.g2o")
    vertices = {int(f[1]): [float(v) for v in f[2:5]] for f in
                (line.split() for line in (out / "graph.g2o").read_text().splitlines()) if f[0] == "VERTEX_SE2"}
    traj = read_tum(out / "trajectory.tum")
    assert len(stamps) == len(vertices) == m["slam"]["nodes"] > 10
    # A node's pose is its own scan's pose in trajectory.tum.
    for i, t in stamps.items():
        k = int(np.flatnonzero(traj.timestamps == t)[0])
        d = traj.poses[k] - vertices[i]
        assert abs(d[0]) < 1e-9 and abs(d[1]) < 1e-9 and abs(np.angle(np.exp(1j * d[2]))) < 1e-9, (i, t, d)


def test_run_with_study_icp_from_a_log_file(simulated, tmp_path):
    p = cli("run", str(simulated / "scans.log"), "--out", str(tmp_path / "icp"), "--matcher", "study-icp")
    assert p.returncode == 0, p.stderr
    assert json.loads((tmp_path / "icp" / "metrics.json").read_text())["matcher"] == "study-icp"


def test_bad_input_file_is_one_line_and_exit_2(tmp_path):
    bad = tmp_path / "bad.log"
    bad.write_text("FLASER 3 1.0 2.0 3.0 0 0 0 0 0 0 1.0 host 1.0\nFLASER 5 1.0 2.0\n")
    p = cli("run", str(bad), "--out", str(tmp_path / "o"))
    assert p.returncode == 2
    assert "Traceback" not in p.stderr
    lines = [line for line in p.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "bad.log:2:" in lines[0], p.stderr
    assert not (tmp_path / "o" / "trajectory.tum").exists()


@pytest.mark.parametrize(
    "args,needle",
    [
        (["run", "/no/such/file.log"], "no such file"),
        (["run", "{tmp}"], "scans.log"),
        (["run", "{sim}", "--matcher", "nope"], "unknown matcher"),
        (["eval", "{sim}/ground_truth.tum"], "exactly one of"),
        (["eval", "{tmp}/x.tum", "--ground-truth", "{sim}/ground_truth.tum"], "x.tum"),
        (["simulate", "--world", "moon", "--out", "{tmp}/s"], "unknown world"),
        (["sweep", "--resolutions", "a,b", "--out", "{tmp}/w"], "--resolutions"),
        (["config", "--config", "{tmp}/missing.toml"], "missing.toml"),
        (["run", "{sim}", "--config", "{tmp}/bad_slam.toml"], "bad_slam.toml: [slam.frontend] prediction: unknown variant `sometimes`"),
        (["run", "{sim}", "--config", "{tmp}/bad_bar.toml"], "bad_bar.toml: [slam.loop_closure] min_score = 1.5: must be within [0, 1]"),
        (["run", "{sim}", "--config", "{tmp}/internal.toml"], "internal.toml: [slam.loop_closure.global] query_points is not an option: it is fixed at 100 (internal)"),
        (["run", "{sim}", "--config", "{tmp}/bad_key.toml"], "bad_key.toml: [slam.loop_closure] dummy: unknown key"),
        (["run", "{sim}", "--config", "{tmp}/bad_map.toml"], "bad_map.toml: [map] cell_m = 0.0: must be within [0.001, 100] metres"),
        (["simulate", "--laps", "100000000", "--out", "{tmp}/s"], "[sim] laps = 100000000: must be within [1, 10000]"),
        (["simulate", "--laps", "10000", "--world", "office", "--out", "{tmp}/s"], "the drive would make about"),
        (["simulate", "--config", "{tmp}/big_lidar.toml", "--out", "{tmp}/s"], "big_lidar.toml: [lidar] beams = 100000000: must be within [1, 100000]"),
        (["optimize", "{tmp}/x.g2o", "--iterations", "-5"], "--iterations must be within [0, 1000000], got -5"),
        (["run", "{tmp}/junk.bag"], "not a ROS bag"),
        (["run", "{tmp}/junk.bag", "--angle-convention", "uniform"], "does not apply to a bag (choose message or carmen)"),
        (["run", "{sim}", "--angle-convention", "message"], "does not apply to a CARMEN log (choose carmen or uniform)"),
    ],
)
def test_bad_arguments_exit_2(args, needle, tmp_path, simulated):
    (tmp_path / "bad_slam.toml").write_text('[slam.frontend]\nprediction = "sometimes"\n')
    (tmp_path / "bad_bar.toml").write_text("[slam.loop_closure]\nmin_score = 1.5\n")
    (tmp_path / "internal.toml").write_text("[slam.loop_closure.global]\nquery_points = 50\n")
    (tmp_path / "bad_key.toml").write_text("[slam.loop_closure]\ndummy = 1\n")
    (tmp_path / "bad_map.toml").write_text("[map]\ncell_m = 0.0\n")
    (tmp_path / "junk.bag").write_text("junk\n")
    (tmp_path / "big_lidar.toml").write_text("[lidar]\nbeams = 100000000\n")
    args = [a.format(tmp=tmp_path, sim=simulated) for a in args]
    p = cli(*args)
    assert p.returncode == 2, (args, p.stdout, p.stderr)
    assert "Traceback" not in p.stderr
    assert needle in p.stderr


def test_config_prints_the_defaults():
    p = cli("config")
    assert p.returncode == 0
    assert "[pattern]" in p.stdout and "search_distance" in p.stdout


def test_demo_writes_everything(tmp_path):
    p = cli("demo", "--out", str(tmp_path / "d"))
    assert p.returncode == 0, p.stderr
    assert "ATE RMSE" in p.stdout and "ΔE" in p.stdout
    for f in ("trajectory.tum", "ground_truth.tum", "map.pgm", "map.yaml", "map.png", "metrics.json"):
        assert (tmp_path / "d" / f).exists(), f
    # The demo is deterministic: 7.2 mm here (46.7 mm with the ICP prior at full weight
    # everywhere, which is what 94fd711 brought in unnoticed; BENCHMARKS.md). A bound at
    # about 4x that, so that another machine's last bits of sin/cos do not fail it but a
    # loss like that one does. It closes 41 loops (88 before the closure budget of
    # `loop_closure/budget.rs`, which skips searches that would repeat a closure just
    # found); at least 20 says loop closure ran and found its places.
    m = json.loads((tmp_path / "d" / "metrics.json").read_text())
    assert m["ate_rmse"] < 0.03 and m["slam"]["loop_closures"] >= 20


def test_sweep_small(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[sweep]\nbeams = 720\n")
    p = cli("sweep", "--out", str(tmp_path / "w"), "--resolutions", "50,100", "--config", str(cfg))
    assert p.returncode == 0, p.stderr
    lines = (tmp_path / "w" / "sweep.csv").read_text().splitlines()
    assert lines[0] == "resolution,algorithm,delta_e,ate_rmse,ms_per_scan,lost"
    assert [line.split(",")[:2] for line in lines[1:]] == [
        ["50", "pattern"], ["50", "study-icp"], ["100", "pattern"], ["100", "study-icp"]
    ]
    assert (tmp_path / "w" / "precision_vs_resolution.png").stat().st_size > 1000
    assert (tmp_path / "w" / "runtime_vs_resolution.png").stat().st_size > 1000


def test_optimize_reaches_the_optimum_of_a_consistent_graph(tmp_path):
    # A square loop whose edges agree exactly: the optimum has chi2 = 0.
    g = tmp_path / "square.g2o"
    info = "100 0 0 100 0 1000"
    g.write_text(
        "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1.1 0.1 1.5\nVERTEX_SE2 2 0.9 1.2 3.0\nVERTEX_SE2 3 -0.1 0.8 -1.7\n"
        f"EDGE_SE2 0 1 1 0 1.5707963267948966 {info}\nEDGE_SE2 1 2 1 0 1.5707963267948966 {info}\n"
        f"EDGE_SE2 2 3 1 0 1.5707963267948966 {info}\nEDGE_SE2 3 0 1 0 1.5707963267948966 {info}\n"
    )
    for method in ("dogleg", "levenberg-marquardt"):
        p = cli("optimize", str(g), "--json", "--out", str(tmp_path / "o.g2o"), "--method", method)
        assert p.returncode == 0, p.stderr
        r = json.loads(p.stdout)
        assert r["vertices"] == 4 and r["edges"] == 4 and r["converged"], r
        assert r["initial_chi2"] > 1.0 and r["final_chi2"] < 1e-12
        v = {int(f[1]): [float(x) for x in f[2:5]] for f in (l.split() for l in (tmp_path / "o.g2o").read_text().splitlines()) if f[0] == "VERTEX_SE2"}
        np.testing.assert_allclose(v[2][:2], [1.0, 1.0], atol=1e-9)
    p = cli("optimize", str(g), "--method", "newton")
    assert p.returncode == 2 and "--method must be dogleg or levenberg-marquardt" in p.stderr, p.stderr


def test_optimize_bad_file_names_the_line(tmp_path):
    g = tmp_path / "bad.g2o"
    g.write_text("VERTEX_SE2 0 0 0 0\nEDGE_SE2 0 x\n")
    p = cli("optimize", str(g))
    assert p.returncode == 2 and "bad.g2o: line 2:" in p.stderr and "Traceback" not in p.stderr


def test_failures_are_one_line_with_the_status_of_their_kind():
    from lidarslam import _core
    from lidarslam.cli import failure
    from lidarslam.errors import InputError

    class PanicException(BaseException):  # what pyo3 raises for a Rust panic
        pass

    cases = [
        (InputError("bad line", "x.log", 3), 2, "lidarslam: error: x.log:3: bad line"),
        (_core.InputError("[slam] nope: unknown key"), 2, "lidarslam: error: [slam] nope: unknown key"),
        (_core.IoError("x: cannot read"), 2, "lidarslam: error: x: cannot read"),
        (FileNotFoundError("no such file"), 2, "lidarslam: error: no such file"),
        (_core.NumericalError("numerical failure: solve"), 1, "lidarslam: error: numerical failure: solve"),
        (_core.InternalError("internal error: the background work panicked"), 1, "lidarslam: internal error (InternalError)"),
        (PanicException("index out of bounds\nmore"), 1, "lidarslam: internal error (PanicException): index out of bounds"),
        (KeyError("k"), 1, "lidarslam: internal error (KeyError)"),
        (KeyboardInterrupt(), 130, "lidarslam: interrupted"),
    ]
    for e, status, start in cases:
        code, message = failure(e)
        assert (code, message.startswith(start)) == (status, True), (e, code, message)
        if status == 1 and "internal" in start:
            assert message.splitlines()[1].startswith("lidarslam: this is a bug")
    assert issubclass(_core.InputError, ValueError) and issubclass(_core.NumericalError, ArithmeticError)
