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


def carmen(data: bytes) -> None:
    try:
        for _ in read_carmen(_file(data, "log.log")):
            pass
    except InputError:
        pass


def carmen_gz(data: bytes) -> None:
    """The same bytes as a (usually broken) gzip stream: decompression failures."""
    try:
        for _ in read_carmen(_file(data, "log.log.gz")):
            pass
    except InputError:
        pass


def tum(data: bytes) -> None:
    try:
        read_tum(_file(data, "t.tum"))
    except InputError:
        pass


def relations(data: bytes) -> None:
    try:
        read_relations(_file(data, "r.relations"))
    except InputError:
        pass


def g2o(data: bytes) -> None:
    text = data.decode("utf-8", errors="replace")
    try:
        _core.optimize_g2o(text, 5)
    except (_core.InputError, ValueError):
        pass


TARGETS = {"carmen": carmen, "carmen_gz": carmen_gz, "tum": tum, "relations": relations, "g2o": g2o}
