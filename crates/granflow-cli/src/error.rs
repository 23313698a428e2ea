//! CLI errors: one clear line on stderr, exit status 2 for bad input and 1
//! for failures of a valid request.

use granflow_core::Error;
use std::fmt;

/// An error that ends the command.
#[derive(Debug)]
pub enum CliError {
    /// The user's input is wrong (exit status 2).
    Usage(String),
    /// A valid request failed (exit status 1).
    Failed(String),
    /// Stopped by SIGINT or SIGTERM after saving what was measured (exit status 130).
    Interrupted(String),
}

impl CliError {
    /// The process exit status for this error.
    pub fn exit_code(&self) -> i32 {
        match self {
            CliError::Usage(_) => 2,
            CliError::Failed(_) => 1,
            CliError::Interrupted(_) => 130,
        }
    }
}

impl fmt::Display for CliError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CliError::Usage(m) | CliError::Failed(m) | CliError::Interrupted(m) => f.write_str(m),
        }
    }
}

/// Map a core error to a CLI error, naming parameters as command-line
/// options (`mass_eff` becomes `--mass-eff`).
pub fn from_core(e: Error) -> CliError {
    match e {
        Error::InvalidParameter {
            name,
            value,
            allowed,
        } => CliError::Usage(format!(
            "invalid value {value} for --{}: expected {allowed}",
            name.replace('_', "-")
        )),
        Error::MissingParameter { name, expected } => CliError::Usage(format!(
            "missing --{}: expected {expected}",
            name.replace('_', "-")
        )),
        Error::ConflictingParameters { name, allowed } => CliError::Usage(format!(
            "conflicting --{}: give {}",
            name.replace('_', "-"),
            allowed.replace("mass_eff", "--mass-eff")
        )),
        Error::Unreachable(_) | Error::BadCheckpoint(_) => CliError::Usage(e.to_string()),
        Error::NoConvergence(_) | Error::NotSupported(_) => CliError::Failed(e.to_string()),
    }
}
