"""Options shared by the command line's modules."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

ConfigOpt = Annotated[Optional[Path], typer.Option("--config", "-c", help="TOML file overriding the defaults (see `lidarslam config`).")]
