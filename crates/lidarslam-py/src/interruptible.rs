//! Long core calls that Ctrl-C (or a Python signal handler, e.g. one for SIGTERM) can
//! stop.
//!
//! Python runs signal handlers only on the main thread, between bytecodes: a Rust call
//! that holds the thread until it returns would ignore Ctrl-C for its whole length. So
//! [`run`] does the work on a scoped worker thread, with the GIL released, while the
//! calling thread waits for it in slices of [`POLL`]; between slices it takes the GIL
//! and runs the pending signal handlers (`Python::check_signals`). If a handler raises
//! (KeyboardInterrupt, or whatever it raises), the core is asked to stop
//! (`interrupt::request`): its long loops check the flag and return
//! `Error::Interrupted` promptly; the worker is joined, the request withdrawn, and the
//! handler's exception raised. The object the work was on (a `Slam`) is then left
//! wherever the work stopped: safe to drop, not to be trusted for results.
//!
//! The request is process-wide: a core call made meanwhile on another Python thread
//! stops too (one Ctrl-C stops the program's work, as a user expects).

use std::sync::mpsc;
use std::time::Duration;

use pyo3::prelude::*;

use lidarslam_core::{interrupt, Error};

use crate::errors::{core_error, InternalError};

/// How long the caller waits between two looks at Python's signals: a Ctrl-C is
/// answered within about this much plus the core's own check interval.
const POLL: Duration = Duration::from_millis(30);

/// Runs `work` off the GIL on a worker thread, interruptible by Python signals; its
/// error becomes the Python exception of its kind.
pub(crate) fn run<T, F>(py: Python<'_>, work: F) -> PyResult<T>
where
    T: Send,
    F: FnOnce() -> Result<T, Error> + Send,
{
    std::thread::scope(|scope| {
        let (done_tx, mut done_rx) = mpsc::sync_channel::<()>(1);
        let worker = scope.spawn(move || {
            let result = work();
            let _ = done_tx.send(());
            result
        });
        loop {
            // Released while waiting: the worker (and other Python threads) may need it.
            let rx = &mut done_rx; // `&mut`: a `Receiver` is `Send`, not `Sync`
            let finished = py.detach(move || match rx.recv_timeout(POLL) {
                Ok(()) | Err(mpsc::RecvTimeoutError::Disconnected) => true,
                Err(mpsc::RecvTimeoutError::Timeout) => false,
            });
            if finished {
                break;
            }
            if let Err(raised) = py.check_signals() {
                interrupt::request();
                let _ = py.detach(|| worker.join());
                interrupt::clear();
                return Err(raised);
            }
        }
        match py.detach(|| worker.join()) {
            Ok(result) => result.map_err(|e| raised(py, e)),
            Err(_) => Err(InternalError::new_err(
                "a core call panicked (a bug in lidarslam: please report it)",
            )),
        }
    })
}

/// The Python exception of a core error. For `Error::Interrupted` (a stop requested by
/// a signal watcher, see [`request_interrupt`], while the work ran) the request is
/// withdrawn and the pending signal handler runs here, so that its exception (e.g. the
/// command line's for SIGTERM) is the one raised, once, now: not a KeyboardInterrupt
/// first and the handler's exception again later, in the middle of the cleanup.
pub(crate) fn raised(py: Python<'_>, e: Error) -> PyErr {
    if matches!(e, Error::Interrupted) {
        interrupt::clear();
        if let Err(handler) = py.check_signals() {
            return handler;
        }
    }
    core_error(e)
}

/// Asks the core's long work to stop (it returns `KeyboardInterrupt`, or the exception
/// of the pending signal handler). For a signal watcher: a thread woken by Python's
/// `signal.set_wakeup_fd` while the main thread is inside a core call (lidarslam's
/// command line installs one), so that even calls not run through [`run`] (a `Slam`'s
/// `add_scan`, called once per scan) stop promptly.
#[pyfunction]
pub(crate) fn request_interrupt() {
    interrupt::request();
}
