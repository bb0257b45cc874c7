"""Ctrl-C, SIGTERM and SIGHUP end a command the same way: an exception that unwinds it,
so that every output folder being written is discarded (``output_folder``) and the
previous outputs stay whole; the exit status is 128 + the signal's number.

Imported first by the console script (lidarslam._entry): it imports nothing slow."""

from __future__ import annotations

import signal

HANDLED = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class Interrupted(KeyboardInterrupt):
    """A terminating signal arrived; ``signum`` says which."""

    def __init__(self, signum: int):
        self.signum = signum
        super().__init__(signal.Signals(signum).name)


def _raise(signum: int, frame: object) -> None:
    raise Interrupted(signum)


def install() -> None:
    """Makes SIGINT, SIGTERM and SIGHUP raise :class:`Interrupted` (main thread only;
    a signal that is ignored, e.g. SIGHUP under nohup, stays ignored)."""
    for s in HANDLED:
        try:
            if signal.getsignal(s) is not signal.SIG_IGN:
                signal.signal(s, _raise)
        except (ValueError, OSError):  # not the main thread, or no such signal here
            pass


def exit_status(e: KeyboardInterrupt) -> int:
    """128 + the signal's number (130 for a plain KeyboardInterrupt: SIGINT)."""
    return 128 + (e.signum if isinstance(e, Interrupted) else int(signal.SIGINT))
