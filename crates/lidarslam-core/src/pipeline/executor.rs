//! The deterministic background executor: work handed to one background thread, its
//! result waited for at a point the caller fixes (never "when ready"), so that what the
//! work delivers enters the system at the same place for any timing and thread count.
//! With one thread the work runs at once, on the caller's thread.
//!
//! Work that is still pending when its executor is dropped (the `Slam` deleted
//! mid-run) is cancelled: nothing will wait for it, so it should not go on burning a
//! core. Work polls [`Cancel::check`] at its loop points, which also honours a stop
//! request (`crate::interrupt`).

use std::cell::RefCell;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, Sender};
use std::sync::Arc;

use crate::error::Result;

thread_local! {
    /// The cancellation flag of the work running on this (background) thread.
    static CURRENT: RefCell<Option<Arc<AtomicBool>>> = const { RefCell::new(None) };
}

/// What work polls to know it should stop: its executor dropped, or a stop requested.
/// Taken by the work on the thread it starts on ([`Cancel::current`]), then shared with
/// the threads it fans out to.
#[derive(Clone, Debug, Default)]
pub(crate) struct Cancel(Option<Arc<AtomicBool>>);

impl Cancel {
    /// The flag of the work running on this thread (none outside background work).
    pub(crate) fn current() -> Cancel {
        Cancel(CURRENT.with(|c| c.borrow().clone()))
    }

    /// `Err(Interrupted)` once the work's executor is gone or a stop is requested.
    pub(crate) fn check(&self) -> Result<()> {
        crate::interrupt::check()?;
        match &self.0 {
            Some(flag) if flag.load(Ordering::Relaxed) => Err(crate::Error::Interrupted),
            _ => Ok(()),
        }
    }
}

/// Work for the background thread.
type Job = Box<dyn FnOnce() + Send>;

/// Work handed to the background thread: its result, once waited for.
pub(crate) enum Pending<T> {
    /// The result (or the work's panic) arrives here. (In a mutex only so that `Slam`
    /// is `Sync`, as Python's bindings need.)
    Running(std::sync::Mutex<Receiver<std::thread::Result<T>>>),
    /// Done on the caller's thread (one thread, or no background thread to be had),
    /// with its panic caught as the background thread catches it.
    Done(Result<T>),
}

impl<T> Pending<T> {
    /// The work's result. A panic of the work (a bug) is an [`crate::Error::Internal`]
    /// here, on the caller's thread.
    pub(crate) fn wait(self) -> Result<T> {
        match self {
            Pending::Done(result) => result,
            Pending::Running(rx) => match rx
                .into_inner()
                .map_err(|_| ())
                .and_then(|rx| rx.recv().map_err(|_| ()))
            {
                Ok(result) => result.map_err(panicked),
                Err(()) => Err(crate::Error::Internal {
                    what: "the SLAM's background thread has ended".into(),
                }),
            },
        }
    }
}

/// The error of a panicked work (a bug).
fn panicked(panic: Box<dyn std::any::Any + Send>) -> crate::Error {
    crate::Error::Internal {
        what: format!(
            "the SLAM's background work panicked: {}",
            panic_message(&*panic)
        ),
    }
}

/// Runs `work` here, catching its panic.
fn run_here<T>(work: impl FnOnce() -> T) -> Pending<T> {
    Pending::Done(std::panic::catch_unwind(std::panic::AssertUnwindSafe(work)).map_err(panicked))
}

/// The message a panic was raised with, if it is text.
fn panic_message(panic: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = panic.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = panic.downcast_ref::<String>() {
        s.clone()
    } else {
        "(no message)".into()
    }
}

/// One background thread, started with the first work handed to it; it ends when the
/// executor is dropped.
#[derive(Default)]
pub(crate) struct Background {
    worker: Option<Sender<Job>>,
    /// Set when the executor is dropped: its pending work is then cancelled.
    cancelled: Arc<AtomicBool>,
}

impl Drop for Background {
    fn drop(&mut self) {
        self.cancelled.store(true, Ordering::Relaxed);
    }
}

impl Background {
    /// Runs `work` on the background thread, or here with one thread or if no thread can
    /// be had.
    pub(crate) fn submit<T: Send + 'static>(
        &mut self,
        work: impl FnOnce() -> T + Send + 'static,
    ) -> Pending<T> {
        if rayon::current_num_threads() <= 1 {
            return run_here(work);
        }
        if self.worker.is_none() {
            let (tx, rx) = std::sync::mpsc::channel::<Job>();
            let spawned = std::thread::Builder::new()
                .name("lidarslam-background".into())
                .spawn(move || {
                    for job in rx {
                        job();
                    }
                });
            self.worker = spawned.ok().map(|_| tx);
        }
        let Some(worker) = &self.worker else {
            return run_here(work);
        };
        let (tx, rx) = std::sync::mpsc::sync_channel(1);
        let cancelled = self.cancelled.clone();
        // The thread lives as long as `worker` and catches the work's panics, so the send
        // cannot fail; if it did, the work would be dropped with its sender and `wait`
        // would report that the thread has ended.
        let _ = worker.send(Box::new(move || {
            CURRENT.with(|c| *c.borrow_mut() = Some(cancelled));
            let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(work));
            CURRENT.with(|c| *c.borrow_mut() = None);
            let _ = tx.send(result);
        }));
        Pending::Running(std::sync::Mutex::new(rx))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::thread_pool as pool;

    #[test]
    fn work_runs_in_the_background_or_here_with_the_same_result() {
        for threads in [1, 2] {
            let v = pool(threads).install(|| {
                let mut b = Background::default();
                let p = b.submit(|| 6 * 7);
                p.wait()
            });
            assert_eq!(v, Ok(42), "{threads} thread(s)");
        }
    }

    #[test]
    fn a_panic_in_the_background_is_an_internal_error_not_a_panic() {
        for threads in [1, 2] {
            let r = pool(threads).install(|| {
                let mut b = Background::default();
                let p = b.submit(|| -> u32 { panic!("boom") });
                p.wait()
            });
            match r {
                Err(crate::Error::Internal { what }) => assert!(what.contains("boom"), "{what}"),
                other => panic!("{threads} thread(s): {other:?}"),
            }
        }
        // The thread survives its work's panic: the next work still runs.
        let v = pool(2).install(|| {
            let mut b = Background::default();
            let _ = b.submit(|| -> u32 { panic!("first") }).wait();
            b.submit(|| 1).wait()
        });
        assert_eq!(v, Ok(1));
    }

    #[test]
    fn pending_work_is_cancelled_when_its_executor_is_dropped() {
        let (started_tx, started_rx) = std::sync::mpsc::channel();
        let (done_tx, done_rx) = std::sync::mpsc::channel();
        pool(2).install(move || {
            let mut b = Background::default();
            let _pending = b.submit(move || {
                let cancel = Cancel::current();
                let _ = started_tx.send(());
                // Stands for a long search polling at its loop points.
                let t0 = std::time::Instant::now();
                while cancel.check().is_ok() && t0.elapsed().as_secs() < 60 {
                    std::thread::sleep(std::time::Duration::from_millis(1));
                }
                let _ = done_tx.send(cancel.check());
            });
            started_rx.recv().unwrap();
            drop(b);
        });
        let r = done_rx.recv_timeout(std::time::Duration::from_secs(30));
        assert_eq!(r, Ok(Err(crate::Error::Interrupted)));
        // Outside background work nothing cancels.
        assert_eq!(Cancel::current().check(), Ok(()));
    }
}
