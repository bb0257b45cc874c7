"""Readers and writers: round trips, hand-written CARMEN lines, errors with line numbers."""

from __future__ import annotations

import gzip
import math
import os

import numpy as np
import pytest

from lidarslam.errors import InputError
from lidarslam.io.mapfile import decode_pgm, probabilities_to_pixels
from lidarslam.io import (
    flaser_angles,
    read_carmen,
    read_carmen_poses,
    read_pgm_yaml,
    read_relations,
    read_tum,
    write_carmen,
    write_map_pixels,
    write_pgm_yaml,
    write_tum,
)
from lidarslam.plot import read_png, write_png
from lidarslam.types import Scan, Trajectory


def write_text(path, text: str):
    path.write_text(text)
    return path


# --- TUM -----------------------------------------------------------------------


def test_tum_round_trip(tmp_path):
    rng = np.random.default_rng(10)
    n = 50
    t = 1.7e9 + np.cumsum(rng.uniform(0.05, 0.2, n))
    poses = np.column_stack((rng.uniform(-100, 100, n), rng.uniform(-100, 100, n),
                             rng.uniform(-math.pi, math.pi, n)))
    path = tmp_path / "traj.tum"
    write_tum(path, Trajectory(t, poses))
    lines = path.read_text().splitlines()
    assert lines[0].startswith("#") and len(lines) == n + 1
    fields = lines[1].split()
    assert len(fields) == 8 and float(fields[3]) == 0.0
    back = read_tum(path)
    np.testing.assert_allclose(back.timestamps, t, rtol=0, atol=1e-6)
    np.testing.assert_allclose(back.poses[:, :2], poses[:, :2], rtol=0, atol=1e-9)
    dyaw = (back.poses[:, 2] - poses[:, 2] + math.pi) % (2 * math.pi) - math.pi
    np.testing.assert_allclose(dyaw, 0.0, atol=1e-12)
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]


def test_tum_reads_general_quaternions(tmp_path):
    # yaw 90 deg as an unnormalized quaternion; blank and comment lines skipped
    path = write_text(tmp_path / "a.tum", "# hi\n\n1.5 1 2 3 0 0 2 2\n2.5 0 0 0 0 0 0 1\n")
    tr = read_tum(path)
    assert tr.timestamps.tolist() == [1.5, 2.5]
    np.testing.assert_allclose(tr.poses, [[1, 2, math.pi / 2], [0, 0, 0]], atol=1e-15)


@pytest.mark.parametrize(
    "body, line, reason",
    [
        ("1 2 3 4 0 0 0 1\n1 2 3\n", 2, "expected 8 fields"),
        ("# c\n1 2 x 0 0 0 0 1\n", 2, "not a number: 'x'"),
        ("\n\n\n1 2 nan 0 0 0 0 1\n", 4, "non-finite"),
        ("1 2 3 0 0 0 0 0\n", 1, "zero quaternion"),
    ],
)
def test_tum_errors_name_file_and_line(tmp_path, body, line, reason):
    path = write_text(tmp_path / "bad.tum", body)
    with pytest.raises(InputError) as ei:
        read_tum(path)
    assert str(ei.value).startswith(f"{path}:{line}: ")
    assert reason in str(ei.value)


def test_tum_empty_and_missing(tmp_path):
    with pytest.raises(InputError, match="no poses"):
        read_tum(write_text(tmp_path / "e.tum", "# only a comment\n\n"))
    with pytest.raises(InputError, match="no such file"):
        read_tum(tmp_path / "missing.tum")


def test_tum_write_refuses_non_finite(tmp_path):
    with pytest.raises(ValueError):
        write_tum(tmp_path / "x.tum", Trajectory([0.0], [[np.nan, 0, 0]]))
    assert not list(tmp_path.iterdir())


# --- CARMEN ----------------------------------------------------------------------


def make_scans(rng, n_scans: int, beams: int, angle_min: float, inc: float, rmax: float):
    scans = []
    for k in range(n_scans):
        r = rng.uniform(0.1, 30.0, beams)
        r[rng.integers(0, beams, 3)] = np.nan
        scans.append(Scan(100.0 + 0.1 * k, r, angle_min, inc, range_max=rmax,
                          odometry=(0.1 * k, -0.2 * k, 0.01 * k)))
    return scans


@pytest.mark.parametrize("name", ["scans.log", "scans.log.gz"])
def test_carmen_round_trip_keeps_beam_layout(tmp_path, name):
    rng = np.random.default_rng(11)
    inc = 2 * math.pi / 720  # a 360 deg lidar: no FLASER convention gives this
    scans = make_scans(rng, 5, 720, -math.pi, inc, 25.0)
    path = tmp_path / name
    poses = rng.normal(0, 5, (5, 3))
    write_carmen(path, iter(scans), poses=poses)
    if name.endswith(".gz"):
        with gzip.open(path, "rt") as f:
            assert "FLASER 720" in f.read()
    back = list(read_carmen(path))
    assert len(back) == 5
    for a, b in zip(scans, back):
        assert b.angle_min == a.angle_min and b.angle_increment == a.angle_increment
        assert b.range_max == 25.0 and b.range_min == 0.0
        assert b.timestamp == pytest.approx(a.timestamp, abs=1e-6)
        np.testing.assert_array_equal(np.isnan(b.ranges), np.isnan(a.ranges))
        ok = ~np.isnan(a.ranges)
        np.testing.assert_allclose(b.ranges[ok], a.ranges[ok], atol=5e-5 + 1e-12)
        np.testing.assert_allclose(b.odometry, a.odometry, atol=5e-7)
    traj = read_carmen_poses(path)
    np.testing.assert_allclose(traj.poses, poses, atol=5e-7)


def test_carmen_header_follows_layout_changes(tmp_path):
    rng = np.random.default_rng(12)
    a = make_scans(rng, 2, 181, -math.pi / 2, math.pi / 180, 80.0)
    b = make_scans(rng, 2, 180, math.radians(-89.75), math.pi / 180, 80.0)
    path = tmp_path / "mixed.log"
    write_carmen(path, a + b)
    text = path.read_text()
    assert text.count("# lidarslam FLASER") == 2
    back = list(read_carmen(path))
    assert [s.angle_min for s in back] == [a[0].angle_min] * 2 + [b[0].angle_min] * 2
    assert [len(s.ranges) for s in back] == [181, 181, 180, 180]


def test_carmen_write_without_poses_or_odometry(tmp_path):
    s = Scan(1.25, np.array([1.0, 2.0, 3.0]), -1.0, 1.0)
    path = tmp_path / "x.log"
    write_carmen(path, [s])
    line = [ln for ln in path.read_text().splitlines() if ln.startswith("FLASER")][0]
    assert line.split() == ["FLASER", "3", "1.0000", "2.0000", "3.0000"] + ["0.000000"] * 6 + [
        "1.250000", "lidarslam", "1.250000"]
    (back,) = read_carmen(path)
    assert back.range_max == math.inf and back.angle_min == -1.0
    with pytest.raises(ValueError, match="no scans"):
        write_carmen(tmp_path / "y.log", [])
    with pytest.raises(ValueError, match="poses"):
        write_carmen(tmp_path / "z.log", [s, s], poses=np.zeros((3, 3)))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.log"]


def flaser_line(ranges, pose=(1, 2, 0.5), odom=(3, 4, 0.25), ts=12.5):
    r = " ".join(str(v) for v in ranges)
    p = " ".join(str(v) for v in (*pose, *odom))
    return f"FLASER {len(ranges)} {r} {p} {ts} host {ts + 0.01}"


def test_flaser_hand_written(tmp_path):
    text = "\n".join([
        "# comment",
        "PARAM robot_frontlaser_offset 0.0 nohost 0",
        "ODOM 0 0 0 0 0 0 0.1 host 0.1",
        flaser_line([1.0, "nan", 3.5]),
        "NEFF 12.5",
        "",
        flaser_line([2.0] * 181, ts=13.0).replace(" ", "\t", 5),
    ]) + "\n"
    path = write_text(tmp_path / "f.log", text)
    s1, s2 = read_carmen(path, max_range=80.0)
    assert s1.timestamp == 12.5 and s1.odometry == (3.0, 4.0, 0.25)
    assert s1.ranges[0] == 1.0 and math.isnan(s1.ranges[1]) and s1.ranges[2] == 3.5
    assert s1.angle_min == -math.pi / 2 and s1.angle_increment == pytest.approx(math.pi / 2)
    assert s1.range_max == 80.0
    assert len(s2.ranges) == 181 and s2.angle_increment == pytest.approx(math.radians(1.0))
    traj = read_carmen_poses(path)
    np.testing.assert_allclose(traj.poses, [[1, 2, 0.5], [1, 2, 0.5]])
    assert traj.timestamps.tolist() == [12.5, 13.0]


def test_flaser_angle_conventions():
    assert flaser_angles(181) == (-math.pi / 2, math.pi / 180)
    assert flaser_angles(361, "uniform") == (-math.pi / 2, math.pi / 360)
    assert flaser_angles(180)[1] == math.pi / 180
    assert flaser_angles(360)[1] == math.pi / 360
    assert flaser_angles(180, "uniform")[1] == math.pi / 179
    assert flaser_angles(91)[1] == math.pi / 90
    with pytest.raises(ValueError):
        flaser_angles(180, "sideways")


def test_rawlaser_and_robotlaser_hand_written(tmp_path):
    raw = "RAWLASER1 0 -1.5 3.0 0.01 30.0 0.01 0 3 1.0 2.0 3.0 2 7 8 50.5 host 50.6"
    robot = ("ROBOTLASER1 0 -2.0 4.0 0.5 20.0 0.01 0 4 1 2 3 4 0 "
             "0.2 0.3 0.4 0.1 0.2 0.3 0.5 0.1 1 1 1 60.25 host 60.3")
    p1 = write_text(tmp_path / "raw.log", raw + "\n")
    (s,) = read_carmen(p1)
    assert (s.angle_min, s.angle_increment, s.range_max, s.timestamp) == (-1.5, 0.01, 30.0, 50.5)
    assert s.ranges.tolist() == [1.0, 2.0, 3.0] and s.odometry is None
    with pytest.raises(InputError, match="no pose"):
        read_carmen_poses(p1)
    p2 = write_text(tmp_path / "robot.log", robot + "\n")
    (s,) = read_carmen(p2)
    assert (s.angle_min, s.angle_increment, s.range_max, s.timestamp) == (-2.0, 0.5, 20.0, 60.25)
    assert s.ranges.tolist() == [1, 2, 3, 4] and s.odometry == (0.1, 0.2, 0.3)
    np.testing.assert_allclose(read_carmen_poses(p2).poses, [[0.2, 0.3, 0.4]])


def test_one_laser_stream_per_log(tmp_path):
    raw = "RAWLASER1 0 -1.5 3.0 0.01 30.0 0.01 0 3 1.0 2.0 3.0 0 50.5 host 50.6"
    robot = ("ROBOTLASER1 0 -2.0 4.0 0.5 20.0 0.01 0 4 1 2 3 4 0 "
             "0.2 0.3 0.4 0.1 0.2 0.3 0.5 0.1 1 1 1 60.25 host 60.3")
    path = write_text(tmp_path / "both.log", "\n".join([robot, raw, robot, raw]) + "\n")
    assert [s.timestamp for s in read_carmen(path)] == [60.25, 60.25]
    assert [len(s.ranges) for s in read_carmen(path, message="RAWLASER1")] == [3, 3]
    with pytest.raises(InputError, match="no FLASER messages"):
        list(read_carmen(path, message="FLASER"))


@pytest.mark.parametrize(
    "bad, reason",
    [
        (flaser_line([1.0, 2.0, 3.0]).replace("FLASER 3", "FLASER 180"),
         "FLASER says 180 ranges but the line has 14 fields"),
        ("FLASER", "ends early"),
        ("FLASER x 1 2", "beam count is not a number"),
        ("FLASER 2.5 1 2", "non-negative integer"),
        (flaser_line([1.0, "a", 3.0]), "range 2 is not a number: 'a'"),
        (flaser_line([1.0], pose=(1, "nan", 0)), "pose y is not finite"),
        ("RAWLASER1 0 -1.5 3.0 0.01 30.0 0.01 0 3 1.0 2.0", "ends early"),
        ("RAWLASER1 0 -1.5 3.0 0.01 30.0 0.01 0 3 1.0 2.0 3.0 0 50.5 host",
         "RAWLASER1 says 3 ranges and 0 remissions but the line has 15 fields (expected 16)"),
        ("ROBOTLASER1 0 -2.0 4.0 0.5 20.0 0.01 0 1 1 0 0 0 0 0 0 0 0 0 1 1 1 x host 1",
         "ipc timestamp is not a number"),
        ("# lidarslam FLASER angle_min=0 range_max=1", "lacks angle_increment"),
    ],
)
def test_carmen_bad_lines_name_the_line(tmp_path, bad, reason):
    good = flaser_line([1.0, 2.0])
    path = write_text(tmp_path / "bad.log", "\n".join(["# header", good, "ODOM 1 2 3", bad, good]))
    with pytest.raises(InputError) as ei:
        list(read_carmen(path))
    assert str(ei.value).startswith(f"{path}:4: "), str(ei.value)
    assert reason in str(ei.value)
    assert ei.value.line == 4


def test_carmen_empty_missing_and_bad_arguments(tmp_path):
    path = write_text(tmp_path / "odom.log", "ODOM 0 0 0 0 0 0 1 host 1\n# nothing\n")
    with pytest.raises(InputError, match="no laser messages"):
        list(read_carmen(path))
    with pytest.raises(InputError, match="no such file"):
        read_carmen(tmp_path / "nope.log")  # checked at once, not on iteration
    with pytest.raises(InputError, match="angle convention"):
        read_carmen(path, angle_convention="weird")
    with pytest.raises(InputError, match="unknown laser message"):
        read_carmen(path, message="LASER9")


def test_carmen_reader_streams(tmp_path):
    # the second line is broken; the first scan must arrive before the error
    path = write_text(tmp_path / "s.log", flaser_line([1.0]) + "\nFLASER 5 1\n")
    it = read_carmen(path)
    assert next(it).ranges.tolist() == [1.0]
    with pytest.raises(InputError, match=":2: "):
        next(it)


# --- relations ------------------------------------------------------------------


def test_relations_parse(tmp_path):
    text = ("# timestamp1 timestamp2 x y z roll pitch yaw\n"
            "1232658478.161285 1232658644.149293 1.031273 -0.003531 0.000000 0.000000 -0.000000 -0.009755\n"
            "\n"
            "1.0 2.0 0.5 0.25 0 0 0 3.0\n")
    rel = read_relations(write_text(tmp_path / "r.relations", text))
    assert len(rel) == 2
    assert rel.t1[0] == 1232658478.161285 and rel.t2[1] == 2.0
    assert rel.x.tolist() == [1.031273, 0.5] and rel.y.tolist() == [-0.003531, 0.25]
    assert rel.yaw.tolist() == [-0.009755, 3.0]
    assert rel.poses.shape == (2, 3)


@pytest.mark.parametrize("bad, reason", [("1 2 3 4 5 6 7", "expected 8 fields"),
                                         ("1 2 3 4 0 0 0 q", "yaw is not a number"),
                                         ("1 inf 3 4 0 0 0 1", "t2 is not finite")])
def test_relations_errors(tmp_path, bad, reason):
    path = write_text(tmp_path / "r.relations", "# c\n1 2 3 4 0 0 0 1\n" + bad + "\n")
    with pytest.raises(InputError) as ei:
        read_relations(path)
    assert str(ei.value).startswith(f"{path}:3: ") and reason in str(ei.value)
    with pytest.raises(InputError, match="no relations"):
        read_relations(write_text(tmp_path / "e.relations", "# nothing\n"))


# --- PGM + YAML ---------------------------------------------------------------------


def test_pgm_yaml_round_trip(tmp_path):
    rng = np.random.default_rng(13)
    p = rng.uniform(0, 1, (7, 11))
    p[rng.uniform(size=p.shape) < 0.3] = np.nan
    p[0, 0], p[0, 1], p[-1, -1] = 0.0, 1.0, 50 / 255  # free, occupied, "would be 205"
    pgm, yml = tmp_path / "map.pgm", tmp_path / "map.yaml"
    write_pgm_yaml(pgm, yml, p, 0.05, (-1.5, 2.25))
    meta = yml.read_text()
    for line in ("image: map.pgm", "mode: trinary", "resolution: 0.05",
                 "origin: [-1.5, 2.25, 0.0]", "negate: 0", "occupied_thresh: 0.65",
                 "free_thresh: 0.196"):
        assert line in meta.splitlines()
    data = pgm.read_bytes()
    assert data.startswith(b"P5\n")
    pix = decode_pgm(data)
    assert pix.shape == (7, 11)
    assert pix[-1, 0] == 255 and pix[-1, 1] == 0  # the bottom image row is the min-y row
    assert pix[0, -1] == 204  # a known p that would round to 205 (unknown) is nudged
    q, res, origin = read_pgm_yaml(yml)
    assert res == 0.05 and origin == (-1.5, 2.25)
    np.testing.assert_array_equal(np.isnan(q), np.isnan(p))
    ok = ~np.isnan(p)
    tol = np.where(p[ok] == 50 / 255, 1.5 / 255, 0.5 / 255 + 1e-12)
    assert np.all(np.abs(q[ok] - p[ok]) <= tol)
    assert q[0, 0] == 0.0 and q[0, 1] == 1.0


def test_pgm_pixel_values_and_flip(tmp_path):
    p = np.array([[0.0, 1.0], [np.nan, 0.5]])  # row 0 = min y
    pgm = tmp_path / "m.pgm"
    write_pgm_yaml(pgm, tmp_path / "m.yaml", p, 0.1, (0.0, 0.0))
    data = pgm.read_bytes()
    assert data[-4:] == bytes([205, 128, 255, 0])  # image row 0 = the max-y row
    with pytest.raises(ValueError):
        write_pgm_yaml(pgm, tmp_path / "m.yaml", np.array([[1.5]]), 0.1, (0, 0))


def test_pgm_from_pixels_is_the_pgm_from_probabilities(tmp_path):
    rng = np.random.default_rng(4)
    p = rng.random((3000, 700))  # more than one block of rows
    p[rng.random(p.shape) < 0.2] = np.nan
    write_pgm_yaml(tmp_path / "a.pgm", tmp_path / "a.yaml", p, 0.05, (1.0, -2.0))
    write_map_pixels(tmp_path / "b.pgm", tmp_path / "b.yaml", probabilities_to_pixels(p), 0.05, (1.0, -2.0))
    assert (tmp_path / "a.pgm").read_bytes() == (tmp_path / "b.pgm").read_bytes()
    assert (tmp_path / "a.yaml").read_text().replace("a.pgm", "b.pgm") == (tmp_path / "b.yaml").read_text()
    with pytest.raises(ValueError, match="uint8"):
        write_map_pixels(tmp_path / "c.pgm", tmp_path / "c.yaml", p, 0.05, (0.0, 0.0))
    with pytest.raises(ValueError, match="resolution"):
        write_map_pixels(tmp_path / "c.pgm", tmp_path / "c.yaml", np.zeros((2, 2), np.uint8), 0.0, (0.0, 0.0))


# --- PNG ---------------------------------------------------------------------------


def test_png_round_trip(tmp_path):
    rng = np.random.default_rng(14)
    img = rng.integers(0, 256, (13, 17, 3), dtype=np.uint8)
    path = tmp_path / "x.png"
    write_png(path, img)
    assert path.read_bytes().startswith(b"\x89PNG\r\n\x1a\n")
    np.testing.assert_array_equal(read_png(path), img)
    grey = rng.integers(0, 256, (5, 4), dtype=np.uint8)
    write_png(path, grey)
    np.testing.assert_array_equal(read_png(path), grey)
