//! A process-wide request to stop: long work (searches, optimizations, maps, the
//! simulator) calls [`check`] at its natural loop points and returns
//! [`Error::Interrupted`] once [`request`] has been called, until [`clear`].
//!
//! Why a global flag and not a token passed down: the request comes from a signal
//! (Ctrl-C, SIGTERM) seen by the Python binding's main thread while the work runs on
//! other threads (rayon's, the loop-closure executor's), deep below entry points whose
//! signatures other tools rely on. A check is one relaxed atomic load, negligible at
//! the per-angle, per-iteration or per-band points where it is made.
//!
//! Tests: the flag is the process's, and unit tests run in parallel threads of one
//! process, where a request by one test would interrupt another's work. So the tests
//! that request live in their own test binary, hence their own process
//! (`tests/interrupt.rs`), and take turns there through a mutex.

use std::sync::atomic::{AtomicBool, Ordering};

use crate::error::{Error, Result};

static REQUESTED: AtomicBool = AtomicBool::new(false);

/// Asks all long work in the process to stop (safe from any thread).
pub fn request() {
    REQUESTED.store(true, Ordering::Relaxed);
}

/// Withdraws the request (once the interrupted call has returned).
pub fn clear() {
    REQUESTED.store(false, Ordering::Relaxed);
}

/// Has a stop been requested?
#[inline]
pub fn requested() -> bool {
    REQUESTED.load(Ordering::Relaxed)
}

/// `Err(Error::Interrupted)` once a stop has been requested.
#[inline]
pub fn check() -> Result<()> {
    if requested() {
        Err(Error::Interrupted)
    } else {
        Ok(())
    }
}
