"""Property tests (hypothesis) on every reader and on the config loader: arbitrary
lines of plausible and implausible tokens either parse or end in InputError naming the
file, never another exception; what the writers write reads back the same. Seeded
(derandomized), so a run is reproducible; the examples are few enough to stay quick."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lidarslam import _core
from lidarslam.config import Config, dump_config, load_config
from lidarslam.errors import InputError
from lidarslam.io import read_carmen, read_relations, read_tum, write_carmen, write_tum
from lidarslam.types import Scan, Trajectory

SETTINGS = settings(max_examples=150, derandomize=True, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

NUMBERS = st.one_of(
    st.integers(-(10**20), 10**20).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["nan", "-inf", "inf", "1e308", "1e-320", "-0", "0x10", "1_0", "", "１"]),
)
WORDS = st.sampled_from(["FLASER", "RAWLASER1", "ROBOTLASER1", "ODOM", "PARAM", "#", "host", "EDGE_SE2",
                         "VERTEX_SE2", "FIX", "\x00", "\t", "é"])
TOKENS = st.one_of(NUMBERS, WORDS)
LINES = st.lists(st.lists(TOKENS, max_size=30).map(" ".join), max_size=12).map("\n".join)


def parsed_or_refused(parse, path: Path) -> None:
    try:
        parse(path)
    except InputError as e:
        assert str(e).startswith(str(path)), e  # names the file, in one line
        assert "\n" not in str(e).strip(), e


def write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8", errors="surrogatepass")
    return p


@SETTINGS
@given(text=LINES)
def test_carmen_lines(tmp_path, text):
    parsed_or_refused(lambda p: list(read_carmen(p)), write(tmp_path, "x.log", text))


@SETTINGS
@given(n=st.integers(0, 12), tail=st.lists(NUMBERS, min_size=0, max_size=24))
def test_flaser_lines_of_any_length(tmp_path, n, tail):
    # A FLASER line's count against its fields: too few, exact, too many.
    text = " ".join(["FLASER", str(n), *tail, "host", "1.0"])
    parsed_or_refused(lambda p: list(read_carmen(p)), write(tmp_path, "f.log", text))


@SETTINGS
@given(text=LINES)
def test_tum_lines(tmp_path, text):
    parsed_or_refused(read_tum, write(tmp_path, "x.tum", text))


@SETTINGS
@given(text=LINES)
def test_relations_lines(tmp_path, text):
    parsed_or_refused(read_relations, write(tmp_path, "x.relations", text))


@SETTINGS
@given(text=LINES)
def test_g2o_lines(text):
    try:
        _core.optimize_g2o(text, 3)
    except (_core.InputError, ValueError):
        pass


FINITE = st.floats(-1e6, 1e6, allow_nan=False)


@SETTINGS
@given(
    rows=st.lists(st.tuples(st.floats(0, 1e9), FINITE, FINITE, st.floats(-math.pi, math.pi)), min_size=1, max_size=20)
)
def test_tum_round_trip(tmp_path, rows):
    a = np.array(rows, dtype=np.float64)
    path = tmp_path / "r.tum"
    write_tum(path, Trajectory(a[:, 0], a[:, 1:]))
    back = read_tum(path)
    assert np.allclose(back.timestamps, a[:, 0], atol=1e-9, rtol=0)
    assert np.array_equal(back.poses[:, :2], a[:, 1:3])
    assert np.allclose(np.angle(np.exp(1j * (back.poses[:, 2] - a[:, 3]))), 0.0, atol=1e-9)


@SETTINGS
@given(
    ranges=st.lists(st.lists(st.one_of(st.floats(0, 50), st.just(math.nan)), min_size=0, max_size=40), min_size=1, max_size=6),
    inc=st.floats(1e-4, 0.1),
)
def test_carmen_round_trip(tmp_path, ranges, inc):
    scans = [Scan(float(k), np.array(r, dtype=np.float64), -1.0, inc, range_max=60.0) for k, r in enumerate(ranges)]
    path = tmp_path / "s.log"
    write_carmen(path, scans)
    back = list(read_carmen(path))
    assert len(back) == len(scans)
    for a, b in zip(scans, back):
        assert b.angle_increment == a.angle_increment and b.angle_min == a.angle_min
        assert np.allclose(np.nan_to_num(b.ranges, nan=-1), np.nan_to_num(np.round(a.ranges, 4), nan=-1), atol=1e-9)


def _config_keys() -> list[tuple[str, ...]]:
    table = tomllib.loads(dump_config(Config()))
    keys: list[tuple[str, ...]] = []

    def walk(t: dict, path: tuple[str, ...]) -> None:
        for k, v in t.items():
            if isinstance(v, dict):
                walk(v, path + (k,))
            else:
                keys.append(path + (k,))

    walk(table, ())
    return keys


KEYS = _config_keys()
VALUES = st.one_of(
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.text(max_size=8),
    st.lists(st.floats(allow_nan=True), max_size=3),
    st.just({}),
)


def _toml(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else "-inf" if v == -math.inf else repr(v))
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + v.encode("unicode_escape").decode("ascii").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    return "{}"


@SETTINGS
@given(changes=st.lists(st.tuples(st.sampled_from(KEYS), VALUES), min_size=1, max_size=4))
def test_config_values(tmp_path, changes):
    # A value of any type at any key: a Config, or one InputError naming the file.
    tables: dict[tuple[str, ...], list[str]] = {}
    for key, value in changes:
        tables.setdefault(key[:-1], []).append(f"{key[-1]} = {_toml(value)}")
    text = "\n".join(f"[{'.'.join(t)}]\n" + "\n".join(dict.fromkeys(lines)) for t, lines in tables.items())
    path = write(tmp_path, "c.toml", text)
    try:
        load_config(path)
    except InputError as e:
        assert str(e).startswith(str(path)) and "\n" not in str(e), e


def test_the_config_keys_are_all_there():
    # The [slam] tables hold only the public options (the rest are internal constants).
    slam = [k for k in KEYS if k[0] == "slam"]
    assert 20 <= len(slam) <= 25 and len(KEYS) > 50, len(KEYS)
    assert ("slam", "frontend", "window_m") in KEYS and ("sim", "laps") in KEYS
