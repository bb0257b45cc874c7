"""Configuration: defaults in code, the dumped default file, overrides and their errors."""

from __future__ import annotations

import re
import subprocess
import tomllib
from pathlib import Path

import pytest

from lidarslam import _core
from lidarslam.config import Config, apply_overrides, dump_config, load_config, slam_settings
from lidarslam.errors import InputError

ROOT = Path(__file__).resolve().parents[1]


def test_default_toml_is_the_dump_of_the_defaults():
    assert (ROOT / "config" / "default.toml").read_text() == dump_config(Config())


def test_every_key_has_a_comment():
    lines = dump_config(Config()).splitlines()
    for k, line in enumerate(lines):
        if "=" in line and not line.startswith("#"):
            # Python's sections: a comment after the value; the core's: comment lines above.
            assert "  # " in line or lines[k - 1].startswith("#"), line


def test_the_dump_reads_back_as_the_defaults():
    data = tomllib.loads(dump_config(Config()))
    assert _core.slam_options(data["slam"]) == _core.slam_options()
    assert apply_overrides(Config(), data) == Config(slam=data["slam"])


def test_each_slam_default_is_defined_once_in_the_core():
    """No [slam] key or default is restated in Python: the Python package holds no table
    of them, and the effective options come from the core."""
    sources = "\n".join(p.read_text() for p in (ROOT / "python" / "lidarslam").rglob("*.py"))
    for key in ("min_seen", "retry_below_score", "global_path_margin", "path_margin_m", "prior_fade", "scans_per_submap"):
        assert not re.search(rf"\b{key}\b", sources), key
    s = slam_settings(Config())
    assert s["loop_closure"]["min_score"] == 0.65 and s["frontend"]["scans_per_submap"] == 40
    # Internal constants are no keys: not in the effective options either.
    assert "min_seen" not in s["loop_closure"] and "icp" not in s["frontend"]


def test_overrides_and_errors(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text("[pattern]\ncells_per_m = 200\n[slam.loop_closure]\nevery = 5\n")
    cfg = load_config(p)
    assert cfg.pattern.cells_per_m == 200.0
    assert slam_settings(cfg)["loop_closure"]["every"] == 5
    assert slam_settings(cfg)["loop_closure"]["min_score"] == 0.65
    for text, message in (
        ("[pattern]\ncells_per_mm = 200\n", "unknown key `cells_per_mm` in \\[pattern\\], did you mean `cells_per_m`\\?"),
        ("[slam.loop_closure]\nmin_scor = 0.5\n", r"c.toml: \[slam.loop_closure\] min_scor: unknown key, did you mean `min_score`\?"),
        ("[nope]\n", "unknown section"),
        ("[pattern]\ncells_per_m = 'high'\n", "expected float"),
        ("[pattern\n", "not valid TOML"),
        ("[slam.loop_closure]\ndummy = 1\n", r"c.toml: \[slam.loop_closure\] dummy: unknown key"),
        ("[slam.frontend]\nmin_rotation_deg = -1\n", r"c.toml: \[slam.frontend\] min_rotation_deg = -1.0: must be within \[0, 360\] degrees"),
        ("[slam.frontend.icp]\nprior_fade = -1\n", r"c.toml: \[slam.frontend.icp\] prior_fade is not an option: it is fixed at 3.0 \(internal\)"),
        ("[slam.frontend]\nicp_min_score = 0.5\n", r"c.toml: \[slam.frontend\] icp_min_score is not an option: it is fixed at 0.7 \(internal\)"),
        ("[slam.frontend]\nwindow_m = 'wide'\n", r"c.toml: \[slam.frontend\] window_m: invalid type"),
        ("[slam]\nloop_every = 5\n", r"c.toml: \[slam\] loop_every: unknown key .*moved to nested tables"),
        ("[map]\ncell_m = 0\n", r"c.toml: \[map\] cell_m = 0.0: must be within \[0.001, 100\] metres"),
    ):
        p.write_text(text)
        with pytest.raises(InputError, match=message):
            load_config(p)
    with pytest.raises(InputError, match="no such file"):
        load_config(tmp_path / "missing.toml")


def test_a_dummy_key_is_one_line_naming_file_and_key_path(tmp_path):
    import sys

    p = tmp_path / "my.toml"
    p.write_text("[slam.loop_closure.global]\nnot_an_option = true\n")
    r = subprocess.run([sys.executable, "-m", "lidarslam.cli", "config", "--config", str(p)], capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [f"lidarslam: error: {p}: [slam.loop_closure.global] not_an_option: unknown key " + r.stderr.split("unknown key ", 1)[1].strip()]
    assert "Traceback" not in r.stderr
