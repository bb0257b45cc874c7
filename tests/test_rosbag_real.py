"""ROS bag reader on the real bags of the data folder (skipped without them)."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")

from lidarslam.io import read_bag  # noqa: E402
from tiny_bags import assert_same_scans, generic_only  # noqa: E402


@pytest.fixture(scope="module")
def real(request):
    """``name -> (BagInfo, scans, seconds to read)``, each bag read once."""
    cache: dict[str, tuple] = {}

    def get(path: Path):
        if not path.exists():
            pytest.skip(f"{path} is not in the data folder")
        if path not in cache:
            t = time.perf_counter()
            scans = read_bag(path)
            got = list(scans)
            seconds = time.perf_counter() - t
            cache[path] = (scans.info, got, seconds)
            print(f"\n{path.name}: {len(got)} scans read in {seconds:.2f} s ({scans.info.reader})")
        return cache[path]

    return get


def test_real_intel(shared_data: Path, real):
    info, scans, seconds = real(shared_data / "intel" / "intel.orig.bag")
    assert info.scan_count == len(scans) == 13631
    assert info.laser_offset == (0.0, 0.0, 0.0) and info.base_frame == "base_link"
    assert info.first_stamp == pytest.approx(976052857.34, abs=0.01)
    assert info.last_stamp == pytest.approx(976055548.63, abs=0.01)
    # sensor order: header.seq 0..13630 in turn, while the stamps step back 631 times
    # (the bag itself is in stamp order; its stamps are the log's bursty IPC times)
    assert [s.seq for s in scans] == list(range(13631))
    stamps = np.array([s.timestamp for s in scans])
    assert np.count_nonzero(np.diff(stamps) < 0) == 631
    assert stamps.min() == info.first_stamp and stamps.max() == info.last_stamp
    assert {len(s.ranges) for s in scans} == {180}
    assert info.spread_like_a_converted_carmen_log
    (inc,) = {s.angle_increment for s in scans}  # one layout throughout
    assert inc == pytest.approx(math.pi / 179, abs=1e-8)  # the converter's spacing; CARMEN's is 1 deg:
    assert next(iter(read_bag(info.path, odometry=False, angle_convention="carmen"))).angle_increment == math.pi / 180
    assert {s.range_max for s in scans} == {80.0}
    ranges = np.concatenate([s.ranges for s in scans])
    assert ranges.max() == pytest.approx(81.83, abs=1e-4)  # max-range readings: no return
    assert not any(s.valid()[s.ranges >= 80.0].any() for s in scans[:500])
    assert all(s.odometry is not None for s in scans)


def test_real_fr079(shared_data: Path, real):
    info, scans, _ = real(shared_data / "fr079" / "fr079.orig.bag")
    assert info.scan_count == len(scans) == 4934
    assert info.laser_offset == pytest.approx((0.04, 0.0, 0.0), abs=1e-9)
    assert {len(s.ranges) for s in scans} == {360}
    assert info.spread_like_a_converted_carmen_log
    assert info.first_stamp == pytest.approx(1211.52, abs=0.01)
    assert info.last_stamp == pytest.approx(2272.97, abs=0.01)
    # the first odometry message is stamped 10 ms after the first scan
    assert scans[0].odometry is None and all(s.odometry is not None for s in scans[1:])


def test_real_fr_clinic_mixed_layouts(shared_data: Path, real):
    info, scans, _ = real(shared_data / "fr-clinic" / "fr-clinic_robotlaser.orig.bag")
    assert info.scan_count == len(scans) == 6917
    assert info.laser_offset == pytest.approx((0.22, 0.0, 0.0), abs=1e-9)
    layouts = {(len(s.ranges), round(math.degrees(s.angle_min), 3)) for s in scans}
    assert layouts == {(181, -90.0), (180, -89.75), (180, -89.5), (180, -89.25)}
    assert {round(math.degrees(s.angle_increment), 4) for s in scans} == {1.0}
    assert not info.spread_like_a_converted_carmen_log  # its messages carry the laser's angles
    assert info.first_stamp == pytest.approx(1232658478.16, abs=0.01)
    assert info.last_stamp == pytest.approx(1232663298.32, abs=0.01)


def test_real_ccny_demo_with_broken_index(shared_data: Path, real):
    info, scans, _ = real(shared_data / "ccny-scan-tools-demo" / "demo.bag")
    assert info.reader == "ros1-walker"
    assert info.scan_count == len(scans) == 360
    assert {len(s.ranges) for s in scans} == {681}
    assert info.laser_frame == "/laser" and info.laser_offset is None
    assert info.odometry_topic is None
    assert scans[0].angle_min == pytest.approx(-2.0862, abs=1e-4)
    assert scans[0].angle_increment == pytest.approx(0.006136, abs=1e-6)
    assert (scans[0].range_min, scans[0].range_max) == (pytest.approx(0.02), pytest.approx(5.6))
    assert info.first_stamp == pytest.approx(1282836370.97, abs=0.01)
    assert info.last_stamp == pytest.approx(1282836406.79, abs=0.01)


def test_real_relations_match_scan_stamps(shared_data: Path, real):
    from lidarslam.io import read_relations

    rel_path = shared_data / "intel" / "intel.relations"
    if not rel_path.exists():
        pytest.skip(f"{rel_path} is not in the data folder")
    _info, scans, _ = real(shared_data / "intel" / "intel.orig.bag")
    stamps = np.sort([s.timestamp for s in scans])
    rel = read_relations(rel_path)
    t = np.concatenate([rel.t1, rel.t2])
    i = np.clip(np.searchsorted(stamps, t), 1, len(stamps) - 1)
    nearest = np.minimum(np.abs(stamps[i] - t), np.abs(stamps[i - 1] - t))
    assert nearest.max() < 1e-4


def test_real_fast_path_equals_rosbags(shared_data: Path, real, monkeypatch):
    path = shared_data / "fr-clinic" / "fr-clinic_robotlaser.orig.bag"
    _info, fast, _ = real(path)
    generic_only(monkeypatch)
    assert_same_scans(fast, list(read_bag(path)))
