"""The parsers' fuzz targets, shared by the atheris fuzzer (fuzz_parsers.py) and the
regression tests (tests/test_fuzz.py): each takes the bytes of a file and parses it
as one format. Bad input must end in the reader's InputError (the core's g2o reader:
its InputError, a ValueError); any other exception is a bug the fuzzer reports."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from lidarslam import _core
from lidarslam.errors import InputError
from lidarslam.io import read_carmen, read_relations, read_tum

_DIR = Path(os.environ.get("LIDARSLAM_FUZZ_TMP") or tempfile.mkdtemp(prefix="lidarslam-fuzz-"))


def _file(data: bytes, name: str) -> Path:
    p = _DIR / name
    p.write_bytes(data)
    return p


def _read(parse, data: bytes, name: str) -> None:
    """``parse`` the bytes as file ``name``: it parses, or refuses with InputError."""
    try:
        parse(_file(data, name))
    except InputError:
        pass


def carmen(data: bytes) -> None:
    _read(lambda p: list(read_carmen(p)), data, "log.log")


def carmen_gz(data: bytes) -> None:
    """The same bytes as a (usually broken) gzip stream: decompression failures."""
    _read(lambda p: list(read_carmen(p)), data, "log.log.gz")


def tum(data: bytes) -> None:
    _read(read_tum, data, "t.tum")


def relations(data: bytes) -> None:
    _read(read_relations, data, "r.relations")


def g2o(data: bytes) -> None:
    text = data.decode("utf-8", errors="replace")
    try:
        _core.optimize_g2o(text, 5)
    except (_core.InputError, ValueError):
        pass


G2O_TAGS = ("VERTEX_SE2", "EDGE_SE2", "EDGE_SE2", "FIX", "VERTEX_XY", "EDGE_SE2_XY", "#", "FOO", "VERTEX_SE3:QUAT", "")
G2O_SPECIAL = ("nan", "inf", "-inf", "-1", "0", "1e308", "-0", "1e-320", "x", "99999999999999999999")


def g2o_text(data: bytes) -> str:
    """A g2o file built from the bytes: lines of known and unknown tags, small vertex
    ids, numbers and special values. The Rust parser is not instrumented for coverage,
    so random bytes would rarely reach past its first field; these lines do."""
    it = iter(data)
    lines = []
    for tag_byte in it:
        fields = [G2O_TAGS[tag_byte % len(G2O_TAGS)]]
        for _ in range(next(it, 0) % 14):
            b = next(it, 0)
            kind, v = b % 4, b // 4
            if kind == 0:
                fields.append(str(v % 6))
            elif kind == 1:
                fields.append(repr((v - 32) / 8.0))
            elif kind == 2:
                fields.append(G2O_SPECIAL[v % len(G2O_SPECIAL)])
            else:
                fields.append(repr(float(v % 3)))
        lines.append(" ".join(fields))
    return "\n".join(lines) + "\n"


def g2o_lines(data: bytes) -> None:
    try:
        _core.optimize_g2o(g2o_text(data), 5)
    except (_core.InputError, ValueError):
        pass


TARGETS = {
    "carmen": carmen,
    "carmen_gz": carmen_gz,
    "tum": tum,
    "relations": relations,
    "g2o": g2o,
    "g2o_lines": g2o_lines,
}
