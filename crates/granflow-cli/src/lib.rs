//! # granflow-cli
//!
//! The library behind the `granflow` binary, so that the Python binding runs
//! the same code as the command line:
//!
//! * [`run`]: one case (`granflow run`): [`run::PreparedCase`] loads and
//!   checks a case, [`run::run_case`] runs it and writes `summary.json` and
//!   `run.h5` ([`output`]).
//! * [`sweep`]: a grid of cases (`granflow sweep`, docs/sweeps.md):
//!   [`sweep::run_sweep`] validates every case, runs them several at once and
//!   writes `results.csv` / `results.json`.
//!
//! Errors are [`error::CliError`]: bad input (exit status 2) or a failure of
//! a valid request (exit status 1).

pub mod error;
pub mod output;
pub mod progress;
pub mod run;
pub mod signals;
pub mod sweep;
