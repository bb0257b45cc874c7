"""The `lidarslam` console script. Terminating signals are taken over first, before
the command line's imports (typer, rich, numpy), so that Ctrl-C during start-up ends
in one line, not a traceback. (Python's own start-up, before this module runs, is
outside its reach: a Ctrl-C in those first milliseconds still gets Python's traceback.)"""

from __future__ import annotations

import sys


def entry() -> None:
    from lidarslam import interrupt

    try:
        interrupt.install()
        from lidarslam.cli import main
    except KeyboardInterrupt as e:
        status, message = interrupt.outcome(e.signum if isinstance(e, interrupt.Interrupted) else None)
        print(message, file=sys.stderr)
        sys.exit(status)
    code = main()
    interrupt.uninstall()
    sys.exit(code)
