//! The one error type of the core.

use thiserror::Error;

/// Everything that can go wrong with user data or parameters.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum Error {
    /// A parameter is out of its domain (e.g. a non-positive resolution).
    #[error("invalid parameter `{name}`: {reason}")]
    InvalidParameter { name: &'static str, reason: String },
    /// An option's value fails its check; `section` is the key path of its table.
    #[error("[{section}] {key} = {value}: {reason}")]
    InvalidOption {
        section: String,
        key: &'static str,
        value: String,
        reason: String,
    },
    /// A configuration cannot be read (an unknown key, a value of the wrong type).
    #[error("{message}")]
    Config { message: String },
    /// Input data holds a NaN or infinite value where a finite one is needed.
    #[error("non-finite value in {what}")]
    NonFinite { what: &'static str },
    /// A matcher was given a scan with no usable points.
    #[error("empty scan: {what} has no points")]
    EmptyScan { what: &'static str },
    /// The requested grid or search would need more memory than is sensible.
    #[error("too large: {what}")]
    TooLarge { what: String },
    /// A text input (e.g. a g2o file) is malformed; `line` is 1-based.
    #[error("line {line}: {reason}")]
    Parse { line: usize, reason: String },
    /// A saved system (`Slam::save_state`) cannot be read: not one, another format
    /// version, truncated or corrupt.
    #[error("{reason}")]
    State { reason: String },
    /// Reading or writing a file failed.
    #[error("{path}: {reason}")]
    Io { path: String, reason: String },
    /// A linear solve failed where it should not (e.g. a matrix that is not positive definite).
    #[error("numerical failure: {what}")]
    Numerical { what: String },
    /// The work stopped because a stop was requested (`interrupt::request`, e.g. on Ctrl-C).
    #[error("interrupted")]
    Interrupted,
    /// A bug: something that must not happen did (e.g. a background thread panicked).
    #[error("internal error: {what}")]
    Internal { what: String },
}

pub type Result<T> = std::result::Result<T, Error>;

/// Checks that `value` is finite and strictly positive.
pub(crate) fn positive(name: &'static str, value: f64) -> Result<f64> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(Error::InvalidParameter {
            name,
            reason: format!("must be a finite number > 0, got {value}"),
        })
    }
}

/// Checks that `value` is finite and >= 0.
pub(crate) fn non_negative(name: &'static str, value: f64) -> Result<f64> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(Error::InvalidParameter {
            name,
            reason: format!("must be a finite number >= 0, got {value}"),
        })
    }
}

/// Checks that every coordinate of `points` is finite.
pub(crate) fn finite_points(what: &'static str, points: &[[f64; 2]]) -> Result<()> {
    if points.iter().all(|p| p[0].is_finite() && p[1].is_finite()) {
        Ok(())
    } else {
        Err(Error::NonFinite { what })
    }
}
