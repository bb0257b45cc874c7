//! The core's errors as Python exceptions, one class per kind: bad input (a `ValueError`),
//! I/O (`OSError`), numerical failure (`ArithmeticError`) and internal error (a bug,
//! `RuntimeError`); a stop on request is a `KeyboardInterrupt`. The command line maps
//! bad input to exit status 2 and the others to 1.

use pyo3::create_exception;
use pyo3::exceptions::{
    PyArithmeticError, PyKeyboardInterrupt, PyOSError, PyRuntimeError, PyValueError,
};
use pyo3::PyErr;

use lidarslam_core::Error;

create_exception!(
    lidarslam._core,
    InputError,
    PyValueError,
    "Bad input data or a bad option value (the core's message says which)."
);
create_exception!(
    lidarslam._core,
    IoError,
    PyOSError,
    "Reading or writing a file failed."
);
create_exception!(
    lidarslam._core,
    NumericalError,
    PyArithmeticError,
    "A numerical failure where there should be none (e.g. a solve that failed)."
);
create_exception!(
    lidarslam._core,
    InternalError,
    PyRuntimeError,
    "A bug in lidarslam (e.g. a background thread that panicked): please report it."
);

/// The Python exception of a core error, by its kind.
pub(crate) fn core_error(e: Error) -> PyErr {
    let message = e.to_string();
    match e {
        Error::InvalidParameter { .. }
        | Error::InvalidOption { .. }
        | Error::Config { .. }
        | Error::NonFinite { .. }
        | Error::EmptyScan { .. }
        | Error::TooLarge { .. }
        | Error::Parse { .. }
        | Error::State { .. } => InputError::new_err(message),
        Error::Io { .. } => IoError::new_err(message),
        Error::Numerical { .. } => NumericalError::new_err(message),
        Error::Internal { .. } => InternalError::new_err(message),
        // A stop requested (by a signal, see `interruptible.rs`): what Ctrl-C raises.
        Error::Interrupted => PyKeyboardInterrupt::new_err(message),
    }
}
