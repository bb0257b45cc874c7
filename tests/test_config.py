"""Configuration: defaults in code, the dumped default file, overrides and their errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from lidarslam.config import Config, dump_config, load_config
from lidarslam.errors import InputError

ROOT = Path(__file__).resolve().parents[1]


def test_default_toml_is_the_dump_of_the_defaults():
    assert (ROOT / "config" / "default.toml").read_text() == dump_config(Config())


def test_every_key_has_a_comment():
    for line in dump_config(Config()).splitlines():
        if "=" in line and not line.startswith("#"):
            assert "  # " in line, line


def test_overrides_and_errors(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text("[pattern]\nresolution = 200\n")
    assert load_config(p).pattern.resolution == 200.0
    for text, message in (
        ("[pattern]\nresolutoin = 200\n", "unknown key `resolutoin`"),
        ("[nope]\n", "unknown section"),
        ("[pattern]\nresolution = 'high'\n", "expected float"),
        ("[pattern\n", "not valid TOML"),
    ):
        p.write_text(text)
        with pytest.raises(InputError, match=message):
            load_config(p)
    with pytest.raises(InputError, match="no such file"):
        load_config(tmp_path / "missing.toml")
