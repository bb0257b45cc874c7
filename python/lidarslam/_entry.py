"""The `lidarslam` console script. Terminating signals are taken over first, before
the command line's imports (typer, rich, numpy), so that Ctrl-C during start-up ends
in one line, not a traceback."""

from __future__ import annotations

import sys

from lidarslam import interrupt


def entry() -> None:
    interrupt.install()
    try:
        from lidarslam.cli import main
    except KeyboardInterrupt as e:
        print("lidarslam: interrupted", file=sys.stderr)
        sys.exit(interrupt.exit_status(e))
    sys.exit(main())
