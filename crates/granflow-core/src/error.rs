//! Typed errors of the core crate. The core never panics on user data: every
//! bad parameter becomes an [`Error`] naming the parameter and what is allowed.

use std::fmt;

/// Everything that can go wrong in the core crate on user input.
#[derive(Debug, Clone, PartialEq)]
pub enum Error {
    /// A parameter is outside its allowed range. `name` is the user-facing
    /// name (the CLI option / TOML key without the dashes), `allowed` says
    /// what values are accepted.
    InvalidParameter {
        /// User-facing parameter name, e.g. `"k"` or `"restitution"`.
        name: &'static str,
        /// The rejected value, formatted.
        value: String,
        /// The allowed values, in words.
        allowed: &'static str,
    },
    /// A required parameter is missing.
    MissingParameter {
        /// User-facing parameter name.
        name: &'static str,
        /// What to give, in words.
        expected: &'static str,
    },
    /// Parameters that exclude each other were given together.
    ConflictingParameters {
        /// The first parameter of the conflicting set.
        name: &'static str,
        /// What is allowed, in words.
        allowed: &'static str,
    },
    /// A calibration target that no damping coefficient reaches.
    Unreachable(String),
    /// A numerical procedure did not converge or terminate.
    NoConvergence(String),
    /// A feature that exists in the interface but is not implemented.
    NotSupported(String),
    /// A checkpoint that cannot be resumed: truncated, corrupted, from
    /// another format or version, or written for another case.
    BadCheckpoint(String),
}

impl Error {
    /// Shorthand for [`Error::InvalidParameter`].
    pub fn invalid(name: &'static str, value: f64, allowed: &'static str) -> Self {
        Error::InvalidParameter {
            name,
            value: format!("{value}"),
            allowed,
        }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::InvalidParameter {
                name,
                value,
                allowed,
            } => write!(f, "invalid value {value} for `{name}`: expected {allowed}"),
            Error::MissingParameter { name, expected } => {
                write!(f, "missing `{name}`: expected {expected}")
            }
            Error::ConflictingParameters { name, allowed } => {
                write!(f, "conflicting `{name}`: give {allowed}")
            }
            Error::Unreachable(msg) => write!(f, "unreachable target: {msg}"),
            Error::NoConvergence(msg) => write!(f, "no convergence: {msg}"),
            Error::NotSupported(msg) => write!(f, "not supported: {msg}"),
            Error::BadCheckpoint(msg) => write!(f, "bad checkpoint: {msg}"),
        }
    }
}

impl std::error::Error for Error {}

/// Result alias of the core crate.
pub type Result<T> = std::result::Result<T, Error>;

/// Check that `value` is finite and > 0.
pub(crate) fn positive(name: &'static str, value: f64) -> Result<f64> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(Error::invalid(name, value, "a finite number > 0"))
    }
}

/// Check that `value` is finite and >= 0.
pub(crate) fn non_negative(name: &'static str, value: f64) -> Result<f64> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(Error::invalid(name, value, "a finite number >= 0"))
    }
}
