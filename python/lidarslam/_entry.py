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
    except BaseException as e:
        # A Ctrl-C in an import may arrive wrapped (a RuntimeError from a class's
        # `__set_name__` whose cause it is): it is still the user's Ctrl-C.
        signalled = interrupt.raised_by_signal(e)
        if signalled is None and not isinstance(e, KeyboardInterrupt):
            raise
        status, message = interrupt.outcome(signalled.signum if signalled is not None else None)
        print(message, file=sys.stderr)
        sys.exit(status)
    code = main()
    interrupt.uninstall()
    sys.exit(code)
