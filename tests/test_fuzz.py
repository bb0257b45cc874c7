"""The parsers' fuzz targets (tests/fuzz/): every kept crash input and seed replays
without an unexpected exception, and each target runs under atheris for a short,
seeded run (a few seconds, for CI; RELIABILITY.md says how long the longer runs were)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

FUZZ = Path(__file__).resolve().parent / "fuzz"
sys.path.insert(0, str(FUZZ))

from targets import TARGETS  # noqa: E402

CI_RUNS = 2000  # inputs per target, from a fixed seed: the same inputs every run


def kept_inputs() -> list[tuple[str, Path]]:
    out = []
    for kind in ("seeds", "regressions"):
        for name in TARGETS:
            d = FUZZ / kind / name
            if d.is_dir():
                out += [(name, p) for p in sorted(d.iterdir()) if p.is_file()]
    return out


@pytest.mark.parametrize("name, path", kept_inputs(), ids=lambda v: v.name if isinstance(v, Path) else v)
def test_a_kept_input_parses_or_is_refused(name, path):
    TARGETS[name](path.read_bytes())


@pytest.mark.parametrize("name", list(TARGETS))
def test_a_short_fuzz_run_finds_no_crash(name, tmp_path):
    pytest.importorskip("atheris", reason="atheris has wheels for x86-64 Linux only")
    (tmp_path / "corpus").mkdir()
    p = subprocess.run(
        [sys.executable, str(FUZZ / "fuzz_parsers.py"), name, "-seed=1", f"-runs={CI_RUNS}",
         f"-artifact_prefix={tmp_path}/", str(tmp_path / "corpus"), str(FUZZ / "seeds" / name)],
        capture_output=True, text=True, timeout=300, env={**os.environ, "LIDARSLAM_FUZZ_TMP": str(tmp_path)},
    )
    crashes = sorted(tmp_path.glob("crash-*"))
    assert p.returncode == 0 and not crashes, (p.stderr[-3000:], crashes)
