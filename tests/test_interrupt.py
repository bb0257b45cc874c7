"""Ctrl-C and SIGTERM stop a long core call promptly (issue 19).

Python runs signal handlers only on its main thread, between bytecodes; the binding
runs long core calls on a worker thread and polls for signals meanwhile
(crates/lidarslam-py/src/interruptible.rs). Each test starts a child process whose
core call would take minutes, signals it once the call has started, and expects it
to end with a KeyboardInterrupt within a bound generous for a loaded machine.
"""

import signal
import subprocess
import sys
import time

import pytest

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")

# Ray casting against 20000 segments from 20000 poses, 500 beams each: about 2e11
# ray-segment tests, minutes on one core; the core checks for a stop once per pose.
CHILD = """
import signal, sys
import numpy as np
from lidarslam import _core
if sys.argv[1] == "term":
    def stop(*_):
        raise KeyboardInterrupt("SIGTERM")
    signal.signal(signal.SIGTERM, stop)
rng = np.random.default_rng(0)
segments = rng.uniform(-50, 50, (20000, 4))
circles = np.zeros((0, 3))
poses = np.zeros((20000, 3))
angles = np.linspace(-3.1, 3.1, 500)
print("started", flush=True)
try:
    _core.cast_rays(segments, circles, poses, angles, 100.0)
except KeyboardInterrupt:
    print("interrupted", flush=True)
    sys.exit(3)
print("finished", flush=True)
"""

BOUND_S = 20.0


def _default_signals() -> None:
    # A shell's background job (how CI may start the tests) inherits SIGINT as ignored,
    # and Python then installs no KeyboardInterrupt handler: the child gets the default.
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _interrupt(kind: str, sig: int) -> tuple[int, str, float]:
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, kind], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=_default_signals,
    )
    try:
        assert child.stdout is not None
        assert child.stdout.readline().strip() == "started"
        time.sleep(1.0)  # well inside the call
        t0 = time.monotonic()
        child.send_signal(sig)
        out, err = child.communicate(timeout=BOUND_S)
        return child.returncode, out + err, time.monotonic() - t0
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()


@pytest.mark.parametrize(("kind", "sig"), [("int", signal.SIGINT), ("term", signal.SIGTERM)])
def test_a_signal_stops_a_long_core_call(kind: str, sig: int) -> None:
    code, output, seconds = _interrupt(kind, sig)
    assert code == 3 and "interrupted" in output and "finished" not in output, output
    assert seconds < BOUND_S



ADD_SCAN_CHILD = """
import numpy as np
from lidarslam import _core
a = np.linspace(0, 2 * np.pi, 360, endpoint=False)
room = np.stack([4 * np.cos(a) + 0.3 * np.cos(5 * a), 3 * np.sin(a)], axis=1)
slam = _core.Slam()
for k in range(3):
    slam.add_scan(0.1 * k, room + [0.01 * k, 0.0])
_core.request_interrupt()
try:
    slam.add_scan(0.3, room + [0.03, 0.0])
    print("not interrupted")
except KeyboardInterrupt:
    print("interrupted")
fresh = _core.Slam()  # the request was withdrawn: new work runs
for k in range(3):
    fresh.add_scan(0.1 * k, room + [0.01 * k, 0.0])
print("fresh ok")
"""


def test_a_requested_stop_interrupts_add_scan_once():
    # add_scan runs without the polling worker (a thread per scan would cost more than
    # a dense log's match): the command line's signal watcher calls request_interrupt
    # instead. The request stops the next search, raises once, and is withdrawn. In a
    # child process: the request is the process's.
    p = subprocess.run([sys.executable, "-c", ADD_SCAN_CHILD], capture_output=True, text=True, timeout=120)
    assert p.stdout.split() == ["interrupted", "fresh", "ok"], (p.stdout, p.stderr)


def test_numpys_api_is_looked_up_when_the_core_loads_not_in_a_later_call():
    """rust-numpy runs Python code (numpy.lib.NumpyVersion) on its first look-up of
    numpy's C API and panics if it raises; a signal's exception raised there made a
    run interrupted at its first scan exit as a bug (1) instead of 128 + the signal.
    The core looks the API up while it loads: once loaded, a failing NumpyVersion
    cannot reach a call's array arguments."""
    child = """
import numpy as np
import numpy.lib
from lidarslam import _core
def interrupted(*_):
    raise KeyboardInterrupt("a signal, in the middle of the look-up")
numpy.lib.NumpyVersion = interrupted
rays = _core.cast_rays(np.zeros((1, 4)), np.zeros((0, 3)), np.zeros((1, 3)), np.zeros(3), 1.0)
print(rays.shape)
"""
    done = subprocess.run([sys.executable, "-c", child], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip() == "(1, 3)"


def test_a_panic_after_a_signal_is_reported_as_the_interruption(monkeypatch):
    """Any other glue code that runs Python (and so a signal's handler) inside a core
    call turns the handler's exception into a panic: after a signal, the command ends
    as interrupted, not as a bug."""
    from lidarslam import cli, interrupt

    class PanicException(BaseException):  # pyo3_runtime's, by name
        pass

    monkeypatch.setattr(interrupt, "last_signal", None)
    assert cli.failure(PanicException("boom"))[0] == 1
    monkeypatch.setattr(interrupt, "last_signal", int(signal.SIGTERM))
    assert cli.failure(PanicException("boom")) == (128 + signal.SIGTERM, "lidarslam: interrupted (SIGTERM)")


def test_a_ctrl_c_wrapped_by_an_import_ends_as_the_interruption(monkeypatch, capsys):
    """A Ctrl-C during the command line's imports can surface wrapped: Python turns an
    exception in a class body's ``__set_name__`` (platform's, imported by typer) into a
    RuntimeError whose cause it is. It still ends in the one line, status 130."""
    import types

    from lidarslam import _entry, interrupt

    def wrapped(name):
        try:
            raise interrupt.Interrupted(signal.SIGINT)
        except interrupt.Interrupted as inner:
            raise RuntimeError("Error calling __set_name__ on 'cached_property' instance") from inner

    cli = types.ModuleType("lidarslam.cli")
    cli.__getattr__ = wrapped
    monkeypatch.setitem(sys.modules, "lidarslam.cli", cli)
    monkeypatch.setattr(interrupt, "install", lambda: None)
    with pytest.raises(SystemExit) as exit_:
        _entry.entry()
    assert exit_.value.code == 130
    assert capsys.readouterr().err.strip() == "lidarslam: interrupted"
    assert interrupt.raised_by_signal(RuntimeError("another failure")) is None
