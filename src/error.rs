//! Error types of the core. Each variant carries what a user needs to fix the input.

use std::path::PathBuf;

/// A data file (vehicle, world, schedule) could not be read or is invalid.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// File that was asked for.
        path: PathBuf,
        /// Underlying I/O error.
        source: std::io::Error,
    },
    /// The file is not valid TOML for this schema.
    #[error("{what}: {source}")]
    Parse {
        /// Which kind of file (and path, when known).
        what: String,
        /// The TOML error, with line and column.
        source: Box<toml::de::Error>,
    },
    /// The file parsed but a value is out of its valid range.
    #[error("{what}: invalid value: {reason}")]
    Invalid {
        /// Which kind of file (and path, when known).
        what: String,
        /// What is wrong, naming the key.
        reason: String,
    },
}

/// A configuration passed to a constructor is invalid.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid configuration: {0}")]
pub struct ConfigError(pub String);

/// Checks that a named value is finite and strictly positive.
pub(crate) fn check_positive(name: &str, v: f64) -> Result<(), String> {
    if v.is_finite() && v > 0.0 { Ok(()) } else { Err(format!("{name} must be a finite number > 0 (got {v})")) }
}

/// Checks that a named value is finite and ≥ 0.
pub(crate) fn check_non_negative(name: &str, v: f64) -> Result<(), String> {
    if v.is_finite() && v >= 0.0 { Ok(()) } else { Err(format!("{name} must be a finite number >= 0 (got {v})")) }
}

/// Checks that a named value is finite.
pub(crate) fn check_finite(name: &str, v: f64) -> Result<(), String> {
    if v.is_finite() { Ok(()) } else { Err(format!("{name} must be finite (got {v})")) }
}
