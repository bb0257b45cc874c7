"""Ctrl-C, SIGTERM and SIGHUP end a command the same way: an exception that unwinds it,
so that every output folder being written is discarded (``output_folder``) and the
previous outputs stay whole; the exit status is 128 + the signal's number.

Imported first by the console script (lidarslam._entry): it imports nothing slow."""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Iterator

HANDLED = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class Interrupted(KeyboardInterrupt):
    """A terminating signal arrived; ``signum`` says which."""

    def __init__(self, signum: int):
        self.signum = signum
        super().__init__(signal.Signals(signum).name)


last_signal: int | None = None  # the latest signal :func:`install`'s handlers saw


def raised_by_signal(e: BaseException) -> Interrupted | None:
    """The :class:`Interrupted` that ``e`` is, or that caused it: a signal's exception
    raised inside Python's own machinery can surface wrapped (during an import, a class
    body's ``__set_name__`` turns it into a RuntimeError whose cause it is)."""
    seen: set[int] = set()
    while e is not None and id(e) not in seen:
        if isinstance(e, Interrupted):
            return e
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return None


def _raise(signum: int, frame: object) -> None:
    global last_signal
    last_signal = signum
    raise Interrupted(signum)


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """A section no terminating signal interrupts: a signal arriving meanwhile is
    recorded and delivered (to the handler that was in place) once the section is over.
    Python runs handlers on the main thread at any bytecode, so blocking the signal
    with pthread_sigmask would not do: another thread would receive it. Outside the main
    thread this defers nothing."""
    pending: list[int] = []
    previous: dict[signal.Signals, object] = {}
    try:
        for s in HANDLED:
            h = signal.getsignal(s)
            if h not in (signal.SIG_IGN, None):
                previous[s] = h
                signal.signal(s, lambda signum, frame: pending.append(signum))
    except ValueError:  # not the main thread
        pass
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        if pending:
            h = previous[signal.Signals(pending[0])]
            if callable(h):
                h(pending[0], None)
            else:  # SIG_DFL: the default action, now
                signal.raise_signal(pending[0])


def install() -> None:
    """Makes SIGINT, SIGTERM and SIGHUP raise :class:`Interrupted` (main thread only;
    a signal that is ignored, e.g. SIGHUP under nohup, stays ignored), and starts the
    watcher that stops the core's work when one arrives (:func:`_watch`)."""
    for s in HANDLED:
        try:
            if signal.getsignal(s) is not signal.SIG_IGN:
                signal.signal(s, _raise)
        except (ValueError, OSError):  # not the main thread, or no such signal here
            pass
    _watch()


def uninstall() -> None:
    """Back to the default actions, once the command is over: a signal arriving during
    the interpreter's exit ends it without a traceback."""
    try:
        signal.set_wakeup_fd(-1)
        for s in HANDLED:
            if signal.getsignal(s) is _raise:
                signal.signal(s, signal.SIG_DFL)
    except (ValueError, OSError):
        pass


def _watch() -> None:
    """Python runs a signal's handler on the main thread between bytecodes, so while the
    main thread is inside a core call (a scan being tracked) the handler waits. Python's
    C-level handler does write the signal to the wakeup fd at once: a thread blocked on
    it asks the core to stop (``_core.request_interrupt``), the call returns, and the
    handler's exception unwinds the command."""
    import os
    import sys
    import threading

    try:
        r, w = os.pipe()
        os.set_blocking(w, False)
        signal.set_wakeup_fd(w, warn_on_full_buffer=False)
    except (ValueError, OSError):  # not the main thread
        return

    def watch() -> None:
        while True:
            try:
                data = os.read(r, 64)
            except OSError:
                return
            if not data:
                return
            if any(b in (int(s) for s in HANDLED) for b in data):
                core = sys.modules.get("lidarslam._core")
                if core is not None:  # (not loaded yet: no core work to stop)
                    core.request_interrupt()

    threading.Thread(target=watch, name="lidarslam-signal-watcher", daemon=True).start()


def outcome(signum: int | None) -> tuple[int, str]:
    """The exit status and one-line message of a command ended by signal ``signum``
    (None: a plain KeyboardInterrupt, SIGINT)."""
    signum = int(signal.SIGINT) if signum is None else signum
    by = f" ({signal.Signals(signum).name})" if signum != signal.SIGINT else ""
    return 128 + signum, f"lidarslam: interrupted{by}"
